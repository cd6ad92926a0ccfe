SCENARIO_SRC := $(wildcard scenario/*.c)
$(LIB)/libscenario.a: $(call objs,$(SCENARIO_SRC))
	$(archive)
