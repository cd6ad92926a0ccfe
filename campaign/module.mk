# campaign: the campaign engine (campaign/campaign.h, libcampaign.a; hil campaign is
# its command): JSON through jansson, and the inproc engine runs cases with loop/
# (loop_run) inside the hil executable. The loop libraries go on LDLIBS as well as
# being prerequisites: $^ drops the repeat of libctrl.a that libloop.a needs after it.
CAMPAIGN_SRC := $(wildcard campaign/*.c)
$(LIB)/libcampaign.a: $(call objs,$(CAMPAIGN_SRC))
	$(archive)
$(BIN)/hil: $(LOOP_LIBS)
$(BIN)/hil: LDLIBS += $(LOOP_LIBS) $(LIBS_JSON)

# Campaign speed (build/bench/campaign.json): the paper campaigns' targets, --jobs 2
# against --jobs 1 on the bench engine, Slurm.
BENCHES += $(BIN)/perf_campaign
$(BIN)/perf_campaign: $(call objs,perf/perf_campaign.c) $(TOP_LIBS) $(LOOP_LIBS) | $(E2E_DEPS)
	$(link)
$(BIN)/perf_campaign: LDLIBS += $(LOOP_LIBS) $(LIBS_INIH) $(LIBS_LCM) $(LIBS_JSON)

# The paper's campaigns (docs/campaigns.md): minutes, so not part of make test.
.PHONY: campaigns campaigns-bench
campaigns: all
	@HIL_BUILD=$(BUILD) sh scripts/campaigns.sh
campaigns-bench: all
	@HIL_BUILD=$(BUILD) sh scripts/campaigns.sh --bench
