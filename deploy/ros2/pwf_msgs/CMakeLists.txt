cmake_minimum_required(VERSION 3.8)
project(pwf_msgs)

find_package(ament_cmake REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "srv/Skill.srv"
  "srv/Control.srv"
  "msg/SkillStatus.msg"
  DEPENDENCIES builtin_interfaces
)

ament_package()
