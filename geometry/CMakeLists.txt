# geometry: Cloud SoA, IO adapters (PCL and OpenCV only inside geometry/io), preprocessing,
# normals, plane fit, gripper models, Embree scene wrappers, executors, rigid transforms.
tongs_glob(TONGS_GEOMETRY_SRC ${CMAKE_CURRENT_SOURCE_DIR})
tongs_add_library(geometry SOURCES ${TONGS_GEOMETRY_SRC}
  PUBLIC_DEPS Eigen3::Eigen embree
  PRIVATE_DEPS TBB::tbb ${PCL_IO_SO} ${PCL_COMMON_SO} opencv_core opencv_imgcodecs)
target_include_directories(tongs_geometry SYSTEM PRIVATE ${PCL_INC})
