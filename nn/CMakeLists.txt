# nn: tensor layouts, SIMD conv/pool/dense/ReLU, LeNet model, weight files.
# SIMD through Highway's dynamic dispatch: no -march; every compiled target is checked in tests.
tongs_glob(TONGS_NN_SRC ${CMAKE_CURRENT_SOURCE_DIR})
tongs_add_library(nn SOURCES ${TONGS_NN_SRC}
  PUBLIC_DEPS tongs::geometry
  PRIVATE_DEPS hwy::hwy TBB::tbb)
