cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

# The ROS 2 wheels on PyPI export CMake targets whose include directories name the machine
# that built them (/opt/python/cp311-cp311/...). CMake rejects targets with missing include
# directories at generate time, so configure would exit 1 although the build works. Drop those
# paths; on a regular ROS 2 install no path matches and this loop changes nothing.
get_directory_property(_m4m_imported_targets IMPORTED_TARGETS)
foreach(_m4m_target IN LISTS _m4m_imported_targets)
  get_target_property(_m4m_include_dirs ${_m4m_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_m4m_include_dirs)
    set(_m4m_kept_dirs ${_m4m_include_dirs})
    list(FILTER _m4m_kept_dirs EXCLUDE REGEX "^/opt/python/")
    if(NOT _m4m_kept_dirs STREQUAL _m4m_include_dirs)
      set_target_properties(${_m4m_target} PROPERTIES
        INTERFACE_INCLUDE_DIRECTORIES "${_m4m_kept_dirs}")
    endif()
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
