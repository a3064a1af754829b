scl_add_test(plant SOURCES plant_test.cpp LIBS scl::plant)
