# nn: tensor layouts, SIMD conv/pool/dense/ReLU, LeNet model, weight files.
# SIMD through Highway's dynamic dispatch: no -march; every compiled target is checked in tests.
tongs_glob(TONGS_NN_SRC ${CMAKE_CURRENT_SOURCE_DIR})
tongs_add_library(nn SOURCES ${TONGS_NN_SRC}
  PUBLIC_DEPS tongs::geometry
  PRIVATE_DEPS hwy::hwy TBB::tbb)
# The int8 kernels' float epilogue must round identically in the VNNI and portable paths.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/int8.cc PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
