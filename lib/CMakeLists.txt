# One target per concept; dependencies flow linalg -> plant/signal -> agent -> experiment -> apps.
add_subdirectory(common)
add_subdirectory(linalg)
add_subdirectory(plant)
add_subdirectory(signal)
add_subdirectory(agent)
add_subdirectory(config)
add_subdirectory(io)
add_subdirectory(experiment)
