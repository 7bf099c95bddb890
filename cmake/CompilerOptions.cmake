# One place for language level, warnings, sanitizers and include layout.
# Every tongs target calls tongs_set_target_properties().

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

set(TONGS_SANITIZE_FLAGS "")
if(TONGS_SANITIZE)
  set(TONGS_SANITIZE_FLAGS -fsanitize=${TONGS_SANITIZE} -fno-omit-frame-pointer)
  if(TONGS_SANITIZE MATCHES "undefined")
    list(APPEND TONGS_SANITIZE_FLAGS -fno-sanitize-recover=undefined)
  endif()
  add_compile_options(${TONGS_SANITIZE_FLAGS})
  add_link_options(${TONGS_SANITIZE_FLAGS})
endif()

if(TONGS_NATIVE)
  add_compile_options(-march=native)
endif()

function(tongs_set_target_properties target)
  get_target_property(type ${target} TYPE)
  set(scope PRIVATE)
  if(type STREQUAL "INTERFACE_LIBRARY")
    return()
  endif()
  target_compile_features(${target} PUBLIC cxx_std_20)
  target_compile_options(${target} ${scope}
    -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wno-unused-parameter
    $<$<BOOL:${TONGS_WERROR}>:-Werror>)
endfunction()

# Library helper: tongs_add_library(geometry SOURCES ... DEPS ...) creates tongs_geometry with
# alias tongs::geometry, the project root as its include root (so code says
# #include "geometry/cloud.h"), and installs it in the export set.
function(tongs_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  if(NOT ARG_SOURCES)
    # A folder whose first source has not landed yet still yields a linkable target.
    set(stub ${CMAKE_CURRENT_BINARY_DIR}/tongs_${name}_empty.cc)
    file(WRITE ${stub} "namespace tongs { int ${name}_library_is_empty = 0; }\n")
    set(ARG_SOURCES ${stub})
  endif()
  add_library(tongs_${name} STATIC ${ARG_SOURCES})
  add_library(tongs::${name} ALIAS tongs_${name})
  set_target_properties(tongs_${name} PROPERTIES EXPORT_NAME ${name})
  target_include_directories(tongs_${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
    $<INSTALL_INTERFACE:include/tongs>)
  target_link_libraries(tongs_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  tongs_set_target_properties(tongs_${name})
  set_property(GLOBAL APPEND PROPERTY TONGS_LIBRARIES tongs_${name})
endfunction()

# Globbed sources of one folder (CONFIGURE_DEPENDS: adding a file re-runs CMake).
macro(tongs_glob var dir)
  file(GLOB_RECURSE ${var} CONFIGURE_DEPENDS ${dir}/*.cc)
endmacro()
