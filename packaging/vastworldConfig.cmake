# vastworld's CMake package: find_package(vastworld CONFIG REQUIRED) gives
#   vastworld::vastworld         the shared library (libvastworld.so)
#   vastworld::vastworld_static  the static library (libvastworld.a), whose link interface
#                                carries the system libraries the Rust runtime needs.
# Both take the include directory with vastworld.h and the Vulkan headers it includes.
# Relocatable: paths are found from this file's place (PREFIX/lib/cmake/vastworld).
include(CMakeFindDependencyMacro)
find_dependency(Threads)
find_dependency(Vulkan)

get_filename_component(_vw_prefix "${CMAKE_CURRENT_LIST_DIR}/../../.." ABSOLUTE)

if(NOT TARGET vastworld::vastworld)
  add_library(vastworld::vastworld SHARED IMPORTED)
  set_target_properties(vastworld::vastworld PROPERTIES
    IMPORTED_LOCATION "${_vw_prefix}/lib/libvastworld.so"
    IMPORTED_SONAME "libvastworld.so"
    INTERFACE_INCLUDE_DIRECTORIES "${_vw_prefix}/include"
    INTERFACE_LINK_LIBRARIES "Vulkan::Headers")
endif()

if(NOT TARGET vastworld::vastworld_static)
  add_library(vastworld::vastworld_static STATIC IMPORTED)
  set_target_properties(vastworld::vastworld_static PROPERTIES
    IMPORTED_LOCATION "${_vw_prefix}/lib/libvastworld.a"
    IMPORTED_LINK_INTERFACE_LANGUAGES "C"
    INTERFACE_INCLUDE_DIRECTORIES "${_vw_prefix}/include"
    # `rustc --print native-static-libs` of the staticlib.
    INTERFACE_LINK_LIBRARIES "Vulkan::Headers;Threads::Threads;${CMAKE_DL_LIBS};m;rt;util;gcc_s")
endif()

unset(_vw_prefix)
set(vastworld_FOUND TRUE)
