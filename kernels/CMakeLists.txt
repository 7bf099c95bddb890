# kernels: sampling, local frames, grid search, collision/depth, projection, image encoding.
# Each kernel has a plain serial reference beside its fast path.
tongs_glob(TONGS_KERNELS_SRC ${CMAKE_CURRENT_SOURCE_DIR})
tongs_add_library(kernels SOURCES ${TONGS_KERNELS_SRC}
  PUBLIC_DEPS tongs::geometry
  PRIVATE_DEPS TBB::tbb embree)
# The collision kernels must round exactly as their references (collision_internal.h Dot(),
# spatial_index.h SquaredDistance()): GCC contracts a*b + c into FMA by default even in ISO mode,
# and the AVX-512 target implies FMA.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/collision.cc ${CMAKE_CURRENT_SOURCE_DIR}/collision_avx512.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/collision_avx2.cc
  PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
