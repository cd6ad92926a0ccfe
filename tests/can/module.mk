# SocketCAN tests (run in a VM with Debian's stock kernel, or natively where vcan
# exists). Owned by the CAN/LCM driver work.
#
# tests/can/suite.sh boots the VM (scripts/canvm.sh) and runs tests/can/vm.sh there:
# the canvm smoke test and the bench over vcan0 (tests/can/bench.sh). `make test`
# runs it with the other tests; `make test-can` alone, adding the whole table2-1
# scenario over CAN (about 7.5 minutes more under emulation), ending with its
# "N passed, N failed" line.
CAN_SUITE := tests/can/suite.sh
TESTS += $(CAN_SUITE)

test-can: $(BIN)/hil $(BIN)/plantd $(BIN)/faultd $(BIN)/iod $(BIN)/ctrld $(BIN)/logd
	@HIL_BUILD=$(BUILD) CAN_FULL=1 CANVM_TIMEOUT=$${CANVM_TIMEOUT:-2400} sh $(CAN_SUITE)
