# faultd: fault injection. The logic is libfaults.a.
FAULTS_SRC := faultd/faults.c
$(LIB)/libfaults.a: $(call objs,$(FAULTS_SRC))
	$(archive)
