# ESC node firmware prototype, built and tested on the host.
#   make          warning-clean objects as C99 and C11, and build/libescfw.so for ctypes
#   make test     unit tests, shared vectors and a bounded fuzz run, under ASan + UBSan
#   make clean
# gcc is what every machine here has; `make CC=clang` still works.
ifeq ($(origin CC),default)
CC      := gcc
endif
PYTHON  ?= python3
BUILD   := build
WARN    := -Wall -Wextra -Werror -pedantic -Wshadow -Wconversion -Wstrict-prototypes
OPT     := -O2 -g
SAN     := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
INC     := -Iinclude
SRCS    := src/f16.c src/dronecan_frame.c src/esc_messages.c src/esc_node.c
HDRS    := $(wildcard include/*.h)
VECTORS := $(wildcard ../tests/vectors/*.json)
FUZZ_FRAMES ?= 100000
FUZZ_SEED   ?= 20261214

STDS      := c99 c11
OBJS      := $(foreach s,$(STDS),$(patsubst src/%.c,$(BUILD)/$(s)/%.o,$(SRCS)))
LIB       := $(BUILD)/libescfw.so
TESTS     := $(foreach s,$(STDS),$(BUILD)/test_$(s))
FUZZ      := $(BUILD)/fuzz_frames

.PHONY: all test clean fuzz-libfuzzer
all: $(OBJS) $(LIB)

# One object set per language standard: the code must compile warning-free under both.
$(BUILD)/c99/%.o: src/%.c $(HDRS) | $(BUILD)/c99
	$(CC) -std=c99 $(WARN) $(OPT) $(INC) -c $< -o $@
$(BUILD)/c11/%.o: src/%.c $(HDRS) | $(BUILD)/c11
	$(CC) -std=c11 $(WARN) $(OPT) $(INC) -c $< -o $@

# No sanitizers here: the library is loaded into a Python process that has no ASan runtime.
# Built under a temporary name and renamed, so a process loading it never sees half a file.
$(LIB): $(SRCS) src/codec_api.c $(HDRS) | $(BUILD)
	$(CC) -std=c99 $(WARN) $(OPT) $(INC) -fPIC -shared $(SRCS) src/codec_api.c -o $@.$$$$.tmp && mv -f $@.$$$$.tmp $@

# The vectors as a C include, regenerated when any vector file changes.
$(BUILD)/vectors.inc: tools/vectors_to_c.py $(VECTORS) | $(BUILD)
	$(PYTHON) tools/vectors_to_c.py ../tests/vectors $@

# codec_api.c (the host surface) too: its batch calls are tested against the single ones.
$(BUILD)/test_%: tests/test_main.c tests/check.h $(BUILD)/vectors.inc $(SRCS) src/codec_api.c $(HDRS)
	$(CC) -std=$* $(WARN) -O1 -g $(SAN) $(INC) -I$(BUILD) tests/test_main.c $(SRCS) src/codec_api.c -o $@

$(FUZZ): tests/fuzz_frames.c $(SRCS) $(HDRS) | $(BUILD)
	$(CC) -std=c99 $(WARN) -O1 -g $(SAN) $(INC) tests/fuzz_frames.c $(SRCS) -o $@

test: all $(TESTS) $(FUZZ)
	@for t in $(TESTS); do ./$$t || exit 1; done
	./$(FUZZ) $(FUZZ_FRAMES) $(FUZZ_SEED)

# Coverage-guided fuzzing where clang/libFuzzer exist (gcc-only machines use $(FUZZ) above).
CLANG := $(shell command -v clang 2>/dev/null)
fuzz-libfuzzer: tests/fuzz_libfuzzer.c $(SRCS) $(HDRS) | $(BUILD)
ifeq ($(CLANG),)
	@echo "fuzz-libfuzzer needs clang (not installed); make test runs the plain fuzz harness" >&2; exit 1
else
	$(CLANG) -std=c99 -g -O1 -fsanitize=fuzzer,address,undefined $(INC) tests/fuzz_libfuzzer.c $(SRCS) \
		-o $(BUILD)/fuzz_libfuzzer
	./$(BUILD)/fuzz_libfuzzer -max_total_time=60
endif

$(BUILD) $(BUILD)/c99 $(BUILD)/c11:
	mkdir -p $@

clean:
	rm -rf $(BUILD)
