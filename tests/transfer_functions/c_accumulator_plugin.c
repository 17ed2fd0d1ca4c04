/* A TF plugin with state, written in C against abi/vorloop_tf.h 1.1 (compiled with -std=c99
 * -pedantic -Werror: the check that the 1.1 header, extensions included, is valid C). Each step
 * folds the input bytes into a running hash and counts the steps; the output is {hash, count}
 * (2 x uint64), so it depends on every earlier window. It implements VL_TF_EXT_STATE through the
 * raw ABI. Build variants, each breaking one rule of the table:
 *   TEST_SHORT_TABLE      claims 1.1 but its struct_size ends before get_extension, which aborts:
 *                         the host must never read or call it.
 *   TEST_FUTURE_MINOR     a table of ABI 1.7, longer than the host's: the host must accept it and
 *                         read only the fields it knows.
 *   TEST_BOTH             declares VL_TF_EXT_STATELESS as well as VL_TF_EXT_STATE (refused).
 *   TEST_NULL_LOAD        its state extension has no load_state (refused).
 * Variants for the hot-swap tests (tests/orchestrator/test_hot_swap.cpp), each a plugin a swap
 * must refuse or accept:
 *   TEST_COUNT_OFFSET=<n> a "new version": writes count + n instead of count (same state format).
 *   TEST_SEGV_STEP        its step writes through a null pointer (SIGSEGV).
 *   TEST_FPE_STEP         its step divides an integer by zero (SIGFPE on x86-64).
 *   TEST_STEP_ERROR       its step logs an error and returns VL_TF_ERROR.
 *   TEST_CREATE_FAIL      create logs an error and returns VL_TF_ERROR.
 *   TEST_OTHER_STATE      its state has another tag (ACC2): it refuses an ACC1 state. */
#include "transfer_functions/abi/vorloop_tf.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define ACC_OUTPUT_SIZE 16u
/* The state blob: a tag, then hash and count in native byte order. */
#ifdef TEST_OTHER_STATE
#define ACC_TAG "ACC2"
#else
#define ACC_TAG "ACC1"
#endif
#ifndef TEST_COUNT_OFFSET
#define TEST_COUNT_OFFSET 0u
#endif
#define ACC_TAG_SIZE 4u
#define ACC_STATE_SIZE (ACC_TAG_SIZE + 16u)

typedef struct acc_instance {
  vl_tf_host host;
  vl_tf_port ports[2];
  uint64_t hash;
  uint64_t count;
} acc_instance;

static void acc_error(const acc_instance* a, const char* message) {
  a->host.log(a->host.ctx, VL_TF_LOG_ERROR, message);
}

static vl_tf_status acc_create(const vl_tf_host* host, const char* params, const char* origin,
                               void** instance) {
  acc_instance* a;
  char text[96];
  (void)params;
  (void)origin;
  if (host == NULL || instance == NULL) return VL_TF_ERROR;
#ifdef TEST_CREATE_FAIL
  host->log(host->ctx, VL_TF_LOG_ERROR, "c_accumulator: create refused (TEST_CREATE_FAIL)");
  return VL_TF_ERROR;
#endif
  a = (acc_instance*)malloc(sizeof *a);
  if (a == NULL) return VL_TF_ERROR;
  a->host = *host;
  a->ports[0].name = "in";
  a->ports[0].type_name = "vorloop::test::Bytes";
  a->ports[0].direction = VL_TF_INPUT;
  a->ports[0].max_size = 0;
  a->ports[1].name = "out";
  a->ports[1].type_name = "vorloop::test::Bytes";
  a->ports[1].direction = VL_TF_OUTPUT;
  a->ports[1].max_size = ACC_OUTPUT_SIZE;
  a->hash = 14695981039346656037u; /* FNV-1a offset basis */
  a->count = 0;
  /* Tells the tests which version the host speaks with this plugin. */
  snprintf(text, sizeof text, "c_accumulator: host speaks TF ABI %u.%u",
           (unsigned)VL_TF_ABI_MAJOR_OF(host->abi_version),
           (unsigned)VL_TF_ABI_MINOR_OF(host->abi_version));
  host->log(host->ctx, VL_TF_LOG_DEBUG, text);
  *instance = a;
  return VL_TF_OK;
}

static vl_tf_status acc_get_ports(void* instance, const vl_tf_port** ports, size_t* n_ports) {
  acc_instance* a = (acc_instance*)instance;
  *ports = a->ports;
  *n_ports = 2;
  return VL_TF_OK;
}

static vl_tf_status acc_step(void* instance, const vl_tf_step_io* io) {
  acc_instance* a = (acc_instance*)instance;
  size_t i;
  uint64_t shown;
#ifdef TEST_SEGV_STEP
  {
    volatile uint64_t* volatile nowhere = NULL;
    *nowhere = a->count;
  }
#endif
#ifdef TEST_FPE_STEP
  {
    /* a variable dividend: gcc turns 1 / x into a compare, which would not trap */
    volatile uint64_t zero = 0;
    a->count += a->hash / zero;
  }
#endif
#ifdef TEST_STEP_ERROR
  acc_error(a, "c_accumulator: step refused (TEST_STEP_ERROR)");
  return VL_TF_ERROR;
#endif
  if (io->n_inputs != 1 || io->n_outputs != 1) return VL_TF_ERROR;
  if (io->outputs[0].capacity < ACC_OUTPUT_SIZE) {
    acc_error(a, "c_accumulator: output buffer too small");
    return VL_TF_ERROR;
  }
  for (i = 0; i < io->inputs[0].size; ++i) {
    a->hash ^= io->inputs[0].data[i];
    a->hash *= 1099511628211u; /* FNV-1a prime */
  }
  ++a->count;
  memcpy(io->outputs[0].data, &a->hash, 8);
  shown = a->count + TEST_COUNT_OFFSET;
  memcpy(io->outputs[0].data + 8, &shown, 8);
  io->outputs[0].size = ACC_OUTPUT_SIZE;
  return VL_TF_OK;
}

static void acc_destroy(void* instance) { free(instance); }

#if !defined(TEST_SHORT_TABLE) /* that variant has no extension the host could see */
static vl_tf_status acc_save_state(void* instance, const vl_tf_ostream* stream) {
  acc_instance* a = (acc_instance*)instance;
  uint8_t blob[ACC_STATE_SIZE];
  memcpy(blob, ACC_TAG, ACC_TAG_SIZE);
  memcpy(blob + ACC_TAG_SIZE, &a->hash, 8);
  memcpy(blob + ACC_TAG_SIZE + 8, &a->count, 8);
  if (stream->write(stream->ctx, blob, sizeof blob) != (int64_t)sizeof blob) {
    acc_error(a, "c_accumulator: the host did not take the state");
    return VL_TF_ERROR;
  }
  return VL_TF_OK;
}

#if !defined(TEST_NULL_LOAD)
static vl_tf_status acc_load_state(void* instance, const uint8_t* bytes, size_t size) {
  acc_instance* a = (acc_instance*)instance;
  char text[96];
  if (size != ACC_STATE_SIZE) {
    snprintf(text, sizeof text, "c_accumulator: a state has %u bytes, got %lu",
             (unsigned)ACC_STATE_SIZE, (unsigned long)size);
    acc_error(a, text);
    return VL_TF_ERROR;
  }
  if (memcmp(bytes, ACC_TAG, ACC_TAG_SIZE) != 0) {
    acc_error(a, "c_accumulator: not a c_accumulator state (no ACC1 tag)");
    return VL_TF_ERROR;
  }
  memcpy(&a->hash, bytes + ACC_TAG_SIZE, 8);
  memcpy(&a->count, bytes + ACC_TAG_SIZE + 8, 8);
  return VL_TF_OK;
}
static const vl_tf_state_extension acc_state = {acc_save_state, acc_load_state};
#else
static const vl_tf_state_extension acc_state = {acc_save_state, NULL};
#endif
#ifdef TEST_BOTH
static const vl_tf_stateless_extension acc_stateless = {0};
#endif

static const void* acc_get_extension(const char* id) {
  if (strcmp(id, VL_TF_EXT_STATE) == 0) return &acc_state;
#ifdef TEST_BOTH
  if (strcmp(id, VL_TF_EXT_STATELESS) == 0) return &acc_stateless;
#endif
  return NULL;
}
#endif

#if defined(TEST_SHORT_TABLE) || defined(TEST_FUTURE_MINOR)
static const void* acc_must_not_be_called(const char* id) {
  (void)id;
  abort();
}
#endif

#if defined(TEST_FUTURE_MINOR)
/* What a 1.7 table might look like: the 1.1 table, then a field this host does not know. */
typedef struct acc_table_1_7 {
  vl_tf_plugin v1_1;
  const void* (*added_in_1_7)(const char* id);
} acc_table_1_7;
static const acc_table_1_7 acc_table_future = {{.abi_version = VL_TF_ABI_MAKE_VERSION(1, 7),
                                                .struct_size = sizeof(acc_table_1_7),
                                                .id = "org.vorloop.test.c_accumulator",
                                                .version = "0.1.0",
                                                .create = acc_create,
                                                .get_ports = acc_get_ports,
                                                .step = acc_step,
                                                .destroy = acc_destroy,
                                                .get_extension = acc_get_extension},
                                               acc_must_not_be_called};
#define ACC_TABLE (&acc_table_future.v1_1)
#else
static const vl_tf_plugin acc_table = {.abi_version = VL_TF_ABI_VERSION,
#if defined(TEST_SHORT_TABLE)
                                       .struct_size = VL_TF_PLUGIN_SIZE_1_0,
                                       .get_extension = acc_must_not_be_called,
#else
                                       .struct_size = sizeof(vl_tf_plugin),
                                       .get_extension = acc_get_extension,
#endif
                                       .id = "org.vorloop.test.c_accumulator",
                                       .version = "0.1.0",
                                       .create = acc_create,
                                       .get_ports = acc_get_ports,
                                       .step = acc_step,
                                       .destroy = acc_destroy};
#define ACC_TABLE (&acc_table)
#endif

VL_TF_EXPORT const vl_tf_plugin* vl_tf_entry(uint32_t host_abi_major) {
  /* As strict as a plugin of the 1.0 SDK, which compared the argument with its VL_TF_ABI_VERSION,
   * 1: this checks that a 1.1 host still passes exactly that. */
  return host_abi_major == VL_TF_ABI_MAKE_VERSION(1, 0) ? ACC_TABLE : NULL;
}
