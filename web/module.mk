# web: hil scope's pages. make copies them into $(BUILD)/web, beside uPlot, which npm
# installs (package.json, package-lock.json) into $(BUILD)/npm with playwright-core
# for the scope test; hil scope serves $(BUILD)/web (bin/../web). node_modules stays
# in the build folder, never in the repository.
NPM_DIR := $(BUILD)/npm
WEB_SRC := $(wildcard web/*.html web/*.js web/*.css)
WEB_FILES := $(patsubst web/%,$(BUILD)/web/%,$(WEB_SRC)) \
	$(BUILD)/web/uplot/uPlot.iife.min.js $(BUILD)/web/uplot/uPlot.min.css

$(NPM_DIR)/.stamp: package.json package-lock.json | $(DEPS_STAMP)
	@if ! command -v npm >/dev/null 2>&1; then \
	  echo "make: npm is missing. hil scope's page needs uPlot from npm (package.json)." >&2; \
	  echo "  Debian: sudo apt-get install -y --no-install-recommends nodejs npm" >&2; \
	  echo "  (or run scripts/deps.sh as root, which installs them), then run make again." >&2; \
	  exit 1; fi
	@mkdir -p $(NPM_DIR) && cp package.json package-lock.json $(NPM_DIR)/
	@echo "  NPM     ci in $(NPM_DIR) (uplot, playwright-core)"
	@cd $(NPM_DIR) && npm ci --no-audit --no-fund --loglevel=error >npm.log 2>&1 || { \
	  cat npm.log >&2; \
	  echo "make: npm ci failed in $(NPM_DIR) (it needs the npm registry, or npm's cache)" >&2; \
	  exit 1; }
	@touch $@

$(BUILD)/web/uplot/%: $(NPM_DIR)/.stamp
	@mkdir -p $(@D) && cp $(NPM_DIR)/node_modules/uplot/dist/$* $@

$(BUILD)/web/%: web/%
	@mkdir -p $(@D) && cp $< $@

.PHONY: web
web: $(WEB_FILES)
all: $(WEB_FILES)

# make install: the pages beside the binaries' share folder (hil scope looks in
# bin/../web, then bin/../share/hilbench/web).
.PHONY: install-web
install: install-web
install-web: $(WEB_FILES)
	install -d $(DESTDIR)$(PREFIX)/share/hilbench/web/uplot
	install -m 644 $(filter-out $(BUILD)/web/uplot/%,$(WEB_FILES)) $(DESTDIR)$(PREFIX)/share/hilbench/web/
	install -m 644 $(filter $(BUILD)/web/uplot/%,$(WEB_FILES)) $(DESTDIR)$(PREFIX)/share/hilbench/web/uplot/
