# Lumatrix build.  `make` sets up (deploy/install-deps.sh, idempotent) and
# builds; `make test` builds the tests and fuzzers too and runs the suite;
# `make run` builds only the daemon and its scenes (-j from nproc) and
# starts it on 127.0.0.1:8080; `make bench` runs the benchmarks.  SANITIZE=address,undefined
# builds into build-san/ with the sanitizers.  `make compdb` writes
# compile_commands.json.

ifdef SANITIZE
BUILD ?= build-san
SANFLAGS := -fsanitize=$(SANITIZE) -fno-omit-frame-pointer
else
BUILD ?= build
SANFLAGS :=
endif

CC  ?= cc
CXX ?= c++
PKGS := OpenEXR spng libturbojpeg jansson egl osmesa libmicrohttpd hiredis libcurl

.PHONY: all deps build daemon test run bench compdb clean scenes install test-container
.DEFAULT_GOAL := all

all: deps
	@$(MAKE) --no-print-directory build

deps:
	@bash deploy/install-deps.sh

# make install [PREFIX=/usr/local] [DESTDIR=DIR]: copies a finished build
# where deploy/systemd/ and deploy/Containerfile expect it: the binaries,
# the web page, the built-in scenes.  Shaders are still read from this
# source tree (LM_SHADER_DIR), so keep it where the daemon can read it.
PREFIX ?= /usr/local
install:
	install -d $(DESTDIR)$(PREFIX)/bin $(DESTDIR)$(PREFIX)/share/lumatrix/web \
		$(DESTDIR)$(PREFIX)/share/lumatrix/scenes $(DESTDIR)$(PREFIX)/share/doc/lumatrix/docs
	install -m 755 $(BUILD)/lumatrixd $(BUILD)/lumatrix $(DESTDIR)$(PREFIX)/bin/
	install -m 644 server/web/index.html server/web/app.js server/web/app.css \
		$(DESTDIR)$(PREFIX)/share/lumatrix/web/
	install -m 644 $(BUILD)/scenes/*.glb $(DESTDIR)$(PREFIX)/share/lumatrix/scenes/
	install -m 644 README.md $(DESTDIR)$(PREFIX)/share/doc/lumatrix/
	install -m 644 docs/*.md $(DESTDIR)$(PREFIX)/share/doc/lumatrix/docs/

# Everything below runs after deps, in a sub-make, so pkg-config sees the
# installed packages.
ifneq ($(filter build daemon test-only bench-only scenes $(BUILD)/%,$(MAKECMDGOALS)),)
PKG_CFLAGS := $(shell pkg-config --cflags $(PKGS))
PKG_LIBS   := $(shell pkg-config --libs $(PKGS))
endif

DEFS := -D_GNU_SOURCE -DLM_SHADER_DIR='"$(CURDIR)/shaders"' \
	-DLM_SCENE_DIR='"$(CURDIR)/$(BUILD)/scenes"' \
	-DLM_SRCDIR='"$(CURDIR)"' -DLM_BUILDDIR='"$(CURDIR)/$(BUILD)"'
OPT    ?= -O2 -g
# -fno-math-errno: nothing reads errno after libm, and without it every
# sqrtf in the shading keeps a call to libm for the errno case.
CFLAGS   := -std=c11 $(OPT) -fno-math-errno -Wall -Wextra -MMD -MP -pthread $(DEFS) $(SANFLAGS) \
	-Irenderer -Icli $(PKG_CFLAGS)
CXXFLAGS := -std=c++14 $(OPT) -Wall -Wextra -MMD -MP -pthread $(DEFS) $(SANFLAGS) \
	-Irenderer $(PKG_CFLAGS)
LDFLAGS  := -pthread $(SANFLAGS)
LDLIBS   := $(PKG_LIBS) -lembree3 -ltinygltf -ldraco -lmeshoptimizer -lOpenGL -lopenblas -lstdc++ -lm

LIB_C   := $(wildcard renderer/*.c)
LIB_CXX := $(wildcard renderer/*.cc)
LIB_OBJ := $(LIB_C:%.c=$(BUILD)/%.o) $(LIB_CXX:%.cc=$(BUILD)/%.o)
LIB     := $(BUILD)/liblumatrix.a

SERVER_C   := $(wildcard server/*.c)
SERVER_OBJ := $(SERVER_C:%.c=$(BUILD)/%.o)

# `lumatrix`, the command-line renderer (cli/)
CLI_C   := $(wildcard cli/*.c)
CLI_OBJ := $(CLI_C:%.c=$(BUILD)/%.o)

TEST_C   := $(wildcard tests/*.c)
TEST_OBJ := $(TEST_C:%.c=$(BUILD)/%.o)

GEN_SRC   := $(wildcard scenes/gen_*.c)
GEN_BIN   := $(GEN_SRC:scenes/%.c=$(BUILD)/scenes/%)
GEN_LIB_C := $(filter-out $(GEN_SRC),$(wildcard scenes/*.c))
GEN_LIB   := $(GEN_LIB_C:%.c=$(BUILD)/%.o)
SCENE_GLB := $(GEN_SRC:scenes/gen_%.c=$(BUILD)/scenes/%.glb)

BENCH_C   := $(wildcard bench/*.c)
BENCH_BIN := $(BENCH_C:bench/%.c=$(BUILD)/bench/%)
# bench_table's pieces (bench/table/: reference cache, equal time, report)
BENCH_TABLE_OBJ := $(patsubst %.c,$(BUILD)/%.o,$(wildcard bench/table/*.c))
# the benchmarks' shared harness (bench/harness/: the scene and its VPLs, the
# reference, the truth at random pixels; tests/test_bench_harness.c calls it)
BENCH_HARNESS_OBJ := $(patsubst %.c,$(BUILD)/%.o,$(wildcard bench/harness/*.c))

BINS := $(BUILD)/lumatrix $(BUILD)/tests/run $(BENCH_BIN)
ifneq ($(SERVER_C),)
BINS += $(BUILD)/lumatrixd $(BUILD)/tests/lumatrixd-hooks
endif

# libFuzzer targets (clang): the daemon's job parser, the glTF loader and HTTP,
# their own sources instrumented, the rest from $(LIB); tests/test_daemon_fuzz.c
# runs each for a bounded time over its corpus in tests/fuzz/.
FUZZ_CC   ?= clang
FUZZ_CXX  ?= clang++
FUZZ_FLAGS := -g -O1 -fno-omit-frame-pointer -pthread -MMD -MP $(DEFS) -Irenderer -Iserver $(PKG_CFLAGS)
FUZZ_BIN  := $(BUILD)/fuzz/fuzz_job $(BUILD)/fuzz/fuzz_gltf $(BUILD)/fuzz/fuzz_http
# the HTTP target: the daemon's own sources (main aside) instrumented
FUZZ_HTTP_OBJ := $(BUILD)/fuzz/tests/fuzz/fuzz_http.fo \
	$(patsubst %.c,$(BUILD)/fuzz/%.fo,$(filter-out server/main.c,$(SERVER_C)) \
		renderer/utf8.c renderer/params.c)
# the glTF target: the loader's own sources (C++ glue, byte checks, textures)
FUZZ_GLTF_OBJ := $(BUILD)/fuzz/tests/fuzz/fuzz_gltf.fo $(BUILD)/fuzz/tests/fuzz/tinygltf_impl.fo \
	$(patsubst %,$(BUILD)/fuzz/renderer/%.fo,scene scene_tri scene_tangents scene_gltf gltf_nodes gltf_mesh gltf_morph gltf_access gltf_material gltf_anim gltf_draco gltf_meshopt gltf_check texture)
FUZZ_OBJ  := $(BUILD)/fuzz/tests/fuzz/fuzz_job.fo $(BUILD)/fuzz/server/job_parse.fo \
	$(BUILD)/fuzz/renderer/params.fo $(FUZZ_GLTF_OBJ) $(FUZZ_HTTP_OBJ)
BINS += $(FUZZ_BIN)

$(BUILD)/fuzz/%.fo: %.c
	@mkdir -p $(dir $@)
	$(FUZZ_CC) -std=c11 $(FUZZ_FLAGS) -fsanitize=fuzzer-no-link,address -c $< -o $@

$(BUILD)/fuzz/%.fo: %.cc
	@mkdir -p $(dir $@)
	$(FUZZ_CXX) -std=c++14 $(FUZZ_FLAGS) -fsanitize=fuzzer-no-link,address -c $< -o $@

# tinygltf's implementation, from Debian's header (tests/fuzz/tinygltf_impl.cc)
$(BUILD)/fuzz/tests/fuzz/tinygltf_impl.fo: tests/fuzz/tinygltf_impl.cc
	@mkdir -p $(dir $@)
	$(FUZZ_CXX) -std=c++14 $(FUZZ_FLAGS) -I/usr/include/stb -w \
		-fsanitize=fuzzer-no-link,address -c $< -o $@

# The job parser with the parameter table it checks against (params.c).
$(BUILD)/fuzz/fuzz_job: $(BUILD)/fuzz/tests/fuzz/fuzz_job.fo $(BUILD)/fuzz/server/job_parse.fo \
		$(BUILD)/fuzz/renderer/params.fo $(LIB)
	$(FUZZ_CXX) -fsanitize=fuzzer,address -pthread $^ -o $@ $(LDLIBS)

$(BUILD)/fuzz/fuzz_http: $(FUZZ_HTTP_OBJ) $(LIB)
	$(FUZZ_CXX) -fsanitize=fuzzer,address -pthread $^ -o $@ $(LDLIBS)

$(BUILD)/fuzz/fuzz_gltf: $(FUZZ_GLTF_OBJ) $(LIB)
	$(FUZZ_CXX) -fsanitize=fuzzer,address -pthread $^ -o $@ $(LDLIBS)

build: $(BINS) $(SCENE_GLB)
scenes: $(SCENE_GLB)
# what `make run` needs: the daemon and the built-in scenes (no CLI,
# tests, benchmarks or fuzzers; those build under `make` and `make test`)
daemon: $(BUILD)/lumatrixd $(SCENE_GLB)

$(BUILD)/%.o: %.c
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -c $< -o $@

$(BUILD)/%.o: %.cc
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -c $< -o $@

$(LIB): $(LIB_OBJ)
	@mkdir -p $(dir $@)
	rm -f $@ && ar rcs $@ $^

$(BUILD)/lumatrix: $(CLI_OBJ) $(LIB)
	$(CC) $(LDFLAGS) $^ -o $@ $(LDLIBS)

$(BUILD)/lumatrixd: $(SERVER_OBJ) $(LIB)
	$(CC) $(LDFLAGS) $^ -o $@ $(LDLIBS)

# The daemon with its test-only fault hooks (LM_TEST_HOOKS: the farm's
# poison job), for tests/test_farm.c only; lumatrixd itself has none.
$(BUILD)/hooks/server/%.o: server/%.c
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -DLM_TEST_HOOKS -c $< -o $@

# (the hooks are in the worker's intake and watch: server/farm_worker_local.h)
FARM_HOOKED := $(BUILD)/server/farm_intake.o $(BUILD)/server/farm_watch.o
$(BUILD)/tests/lumatrixd-hooks: $(filter-out $(FARM_HOOKED),$(SERVER_OBJ)) \
		$(FARM_HOOKED:$(BUILD)/%=$(BUILD)/hooks/%) $(LIB)
	@mkdir -p $(dir $@)
	$(CC) $(LDFLAGS) $^ -o $@ $(LDLIBS)

$(BUILD)/tests/run: $(TEST_OBJ) $(GEN_LIB) $(BUILD)/server/job_parse.o $(BUILD)/server/auth.o \
		$(BUILD)/server/options.o $(BUILD)/server/redis_conn.o $(BUILD)/server/log.o \
		$(BUILD)/cli/cli_http.o $(BENCH_HARNESS_OBJ) $(LIB)
	$(CC) $(LDFLAGS) $^ -o $@ $(LDLIBS)

# the benchmarks share the CLI's number parsing (cli/cli_args.c); the
# library goes last, after extra objects such as bench/harness/'s
$(BUILD)/bench/%: $(BUILD)/bench/%.o $(BUILD)/cli/cli_args.o $(LIB)
	$(CC) $(LDFLAGS) $(filter-out $(LIB),$^) $(LIB) -o $@ $(LDLIBS)
$(BUILD)/bench/bench_table: $(BENCH_TABLE_OBJ)
$(BUILD)/bench/bench_budget $(BUILD)/bench/bench_completion $(BUILD)/bench/bench_error \
	$(BUILD)/bench/bench_seeds: $(BENCH_HARNESS_OBJ)

$(BUILD)/scenes/gen_%: $(BUILD)/scenes/gen_%.o $(GEN_LIB) $(LIB)
	$(CC) $(LDFLAGS) $^ -o $@ $(LDLIBS)

$(BUILD)/scenes/%.glb: $(BUILD)/scenes/gen_%
	$< $@

test: all
	@$(MAKE) --no-print-directory test-only

test-only: build
	$(BUILD)/tests/run $(TESTS)

# deploy/Containerfile and deploy/compose.yaml built and run with podman
# (tests/container.sh: root, minutes; not part of make test)
test-container:
	bash tests/container.sh

# the daemon and its scenes only, in parallel on every core, after the
# runtime part of the set-up (make test sets up the test tools)
NPROC := $(shell nproc 2>/dev/null || echo 2)
run:
	@LUMATRIX_DEPS=runtime bash deploy/install-deps.sh
	@$(MAKE) --no-print-directory -j$(NPROC) daemon
	$(BUILD)/lumatrixd --listen 127.0.0.1:8080

bench: all
	@$(MAKE) --no-print-directory bench-only

bench-only: build
	bash bench/run.sh $(BENCH_ARGS)

compdb: deps
	bear --output compile_commands.json -- $(MAKE) --no-print-directory -B build

clean:
	rm -rf build build-san compile_commands.json

-include $(FARM_HOOKED:$(BUILD)/%.o=$(BUILD)/hooks/%.d) $(LIB_OBJ:.o=.d) $(SERVER_OBJ:.o=.d) $(TEST_OBJ:.o=.d) $(GEN_LIB:.o=.d) \
	$(CLI_OBJ:.o=.d) $(GEN_BIN:=.d) $(BENCH_BIN:=.d) $(BENCH_HARNESS_OBJ:.o=.d) \
	$(FUZZ_OBJ:.fo=.d)
.SECONDARY:
