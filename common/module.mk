COMMON_SRC := common/err.c common/cliopt.c common/conf.c common/timeutil.c common/csv.c common/infile.c common/lockinfo.c \
	common/halsampler.c common/procstate.c
$(LIB)/libcommon.a: $(call objs,$(COMMON_SRC))
	$(archive)
