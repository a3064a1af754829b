add_library(scl_plant lti.cpp mass_spring_damper.cpp quadrotor.cpp)
add_library(scl::plant ALIAS scl_plant)
target_link_libraries(scl_plant PUBLIC scl::linalg)
