# kernels: sampling, local frames, grid search, collision/depth, projection, image encoding.
# Each kernel has a plain serial reference beside its fast path.
tongs_glob(TONGS_KERNELS_SRC ${CMAKE_CURRENT_SOURCE_DIR})
tongs_add_library(kernels SOURCES ${TONGS_KERNELS_SRC}
  PUBLIC_DEPS tongs::geometry
  PRIVATE_DEPS TBB::tbb embree)
