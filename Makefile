# touchdown — top-level entry points. `make demo` and `make test` work on a
# fresh Debian 12 machine: they install missing packages, configure build/,
# build, then run.
BUILD_DIR  ?= build
BUILD_TYPE ?= Release
JOBS       ?= $(shell nproc)
CMAKE_ARGS ?=
# ccache (CMakeLists.txt uses it when installed): rewrite this checkout's absolute paths so
# another clone of the tree (CI's fresh one) hits the same cache entries.
export CCACHE_BASEDIR := $(CURDIR)
export CCACHE_NOHASHDIR := 1

.PHONY: all deps configure build test test-sanitize soak chaos demo bench fuzz campaign altitude-sweep calib-eval package clean

all: build

deps:
	@scripts/install-deps

$(BUILD_DIR)/CMakeCache.txt:
	cmake -S . -B $(BUILD_DIR) -DCMAKE_BUILD_TYPE=$(BUILD_TYPE) $(CMAKE_ARGS)

configure: deps $(BUILD_DIR)/CMakeCache.txt

build: configure
	cmake --build $(BUILD_DIR) -j$(JOBS)

test: build
	@scripts/mavlink-peer $(BUILD_DIR)
	cd $(BUILD_DIR) && ctest --output-on-failure -j$(JOBS)

# The daemon's tests under ThreadSanitizer and AddressSanitizer+UBSan (build-san-*).
test-sanitize: deps
	@JOBS=$(JOBS) scripts/test-sanitize

# Two simulated hours of the sim mission at 20x: memory flat, queues bounded (scripts/soak; SOAK_S shortens).
soak: build
	@scripts/soak

# The map judged over 30 drawn worlds (issue 22), 5 of them on the São Tomé DTED when
# ../shared holds it; CAMPAIGN_POSES=window for the own stamps. CI runs 3 (cli.eval_campaign_smoke).
CAMPAIGN_WORLDS ?= 30
CAMPAIGN_SEED   ?= 1
CAMPAIGN_POSES  ?= truth
CAMPAIGN_DEM    ?= ../shared/data/dem/n00_e006_3arc_v2.dt1
CAMPAIGN_DEM_AT ?= 0.3767,6.6808
CAMPAIGN_OUT    ?= $(BUILD_DIR)/campaign-$(CAMPAIGN_POSES)
campaign_dem := $(if $(wildcard $(CAMPAIGN_DEM)),--dem $(CAMPAIGN_DEM)@$(CAMPAIGN_DEM_AT))
campaign: build
	$(BUILD_DIR)/bin/touchdown eval campaign --worlds $(CAMPAIGN_WORLDS) --seed $(CAMPAIGN_SEED) --poses $(CAMPAIGN_POSES) \
	  --out $(CAMPAIGN_OUT) $(campaign_dem)

# Accuracy against altitude (issue 29): one world flown at each altitude, RMFPP beside StereoSGBM
# (a few minutes); ALTITUDE_POSES=window for the own stamps. CI runs a 3-altitude smoke (td_integration_test).
ALTITUDES      ?= 50,100,200,300,500
ALTITUDE_POSES ?= truth
ALTITUDE_WORLD ?= config/worlds/procedural.yaml
altitude-sweep: build
	$(BUILD_DIR)/bin/touchdown eval altitude-sweep --world $(ALTITUDE_WORLD) --altitudes $(ALTITUDES) --poses $(ALTITUDE_POSES) \
	  --out $(BUILD_DIR)/altitude-$(ALTITUDE_POSES)

# Camera-to-GPS/INS calibration over 20 rendered translating sessions (issue 26; about 4 minutes):
# rotation and lever-arm errors against the truth, sigma coverage, the homography method beside.
# CI runs 2 (cli.eval_calib_smoke).
CALIB_SESSIONS      ?= 20
CALIB_SEED          ?= 1
CALIB_ATTITUDE_SIGMA ?= 0.1
calib-eval: build
	$(BUILD_DIR)/bin/touchdown eval calib --sessions $(CALIB_SESSIONS) --seed $(CALIB_SEED) --attitude-sigma-deg $(CALIB_ATTITUDE_SIGMA) \
	  --out $(BUILD_DIR)/eval-calib

# The fault campaign (issue 25): the sim mission under scripted faults, a SIGKILL and a restart
# that must land (scripts/chaos; about 5 minutes); the table lands in chaos-out/chaos.md.
chaos: build
	@BUILD_DIR=$(BUILD_DIR) scripts/chaos

# The Debian package (issue 23): build/touchdown_VERSION_ARCH.deb; install with dpkg -i (README
# "Install on the vehicle").
package: build
	cd $(BUILD_DIR) && cpack -G DEB

demo: build
	@scripts/demo $(BUILD_DIR)

# Benchmarks are built with the rest and run here, never from ctest.
bench: build
	@for b in $(BUILD_DIR)/bin/*_benchmark; do echo "== $$b"; $$b; done

# libFuzzer (clang, ASan+UBSan, recovery off) on the link decoder, the map
# snapshot loader and the sequence text files, FUZZ_SECONDS each; the corpora persist in $(FUZZ_DIR)
# between runs, the snapshot loader's seed is map/fuzz_corpus.
FUZZ_DIR     ?= build-fuzz
FUZZ_SECONDS ?= 60
fuzz: deps
	cmake -S . -B $(FUZZ_DIR) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DTOUCHDOWN_FUZZ=ON > /dev/null
	cmake --build $(FUZZ_DIR) -j$(JOBS) --target td_link_decoder_fuzzer td_mavlink_decoder_fuzzer td_snapshot_fuzzer td_sequence_fuzzer td_config_fuzzer
	mkdir -p $(FUZZ_DIR)/corpus $(FUZZ_DIR)/corpus-snapshot $(FUZZ_DIR)/corpus-sequence $(FUZZ_DIR)/corpus-config
	$(FUZZ_DIR)/bin/td_link_decoder_fuzzer -max_total_time=$(FUZZ_SECONDS) -dict=modules/link/decoder_fuzzer.dict -print_final_stats=1 $(FUZZ_DIR)/corpus
	@mkdir -p $(FUZZ_DIR)/corpus-mavlink
	$(FUZZ_DIR)/bin/td_mavlink_decoder_fuzzer -max_total_time=$(FUZZ_SECONDS) -dict=modules/link/mavlink/decoder_fuzzer.dict -print_final_stats=1 $(FUZZ_DIR)/corpus-mavlink modules/link/mavlink/fuzz_corpus
	$(FUZZ_DIR)/bin/td_snapshot_fuzzer -max_total_time=$(FUZZ_SECONDS) -rss_limit_mb=1024 -print_final_stats=1 $(FUZZ_DIR)/corpus-snapshot map/fuzz_corpus
	$(FUZZ_DIR)/bin/td_sequence_fuzzer -max_total_time=$(FUZZ_SECONDS) -rss_limit_mb=1024 -print_final_stats=1 $(FUZZ_DIR)/corpus-sequence modules/capture/fuzz_corpus
	$(FUZZ_DIR)/bin/td_config_fuzzer -max_total_time=$(FUZZ_SECONDS) -rss_limit_mb=2048 -print_final_stats=1 $(FUZZ_DIR)/corpus-config config

clean:
	rm -rf $(BUILD_DIR) $(FUZZ_DIR) build-san-thread build-san-address
