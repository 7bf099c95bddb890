# Every dependency comes from Debian 12 packages (scripts/setup installs them).
# Names and targets verified in ../shared/reference/toolchain.md.
find_package(Eigen3 3.4 REQUIRED CONFIG)
find_package(TBB 2021 REQUIRED CONFIG)
find_package(embree 3 REQUIRED CONFIG)
find_package(hwy REQUIRED CONFIG)
find_package(yaml-cpp REQUIRED CONFIG)
find_package(CLI11 REQUIRED CONFIG)
find_package(nlohmann_json 3.11 REQUIRED CONFIG)
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(mujoco REQUIRED CONFIG)
find_package(PkgConfig REQUIRED)
pkg_check_modules(MODBUS REQUIRED IMPORTED_TARGET GLOBAL libmodbus)

# PCL, the light way: libpcl_io + libpcl_common only, confined to geometry/io (one TU).
# find_package(PCL) would drag 123 link items (VTK, Qt, OpenNI) into every consumer.
find_library(PCL_IO_SO pcl_io REQUIRED)
find_library(PCL_COMMON_SO pcl_common REQUIRED)
find_path(PCL_INC pcl/io/pcd_io.h PATH_SUFFIXES pcl-1.13 REQUIRED)

if(TONGS_BUILD_TESTS)
  find_package(GTest REQUIRED CONFIG)
endif()
if(TONGS_BUILD_BENCH)
  find_package(benchmark REQUIRED CONFIG)
endif()
