/* A TF plugin written in C against abi/vorloop_tf.h: proves the header is valid C (it is compiled
 * with -std=c99 -pedantic -Werror) and gives the host tests a plugin without the C++ SDK.
 * It copies its input bytes to its output. Build variants:
 *   TEST_ABI_VERSION=<n>   the table claims ABI version n (to test the host's refusal)
 *   TEST_FAIL_AT_WINDOW=<k> step logs an error and returns VL_TF_ERROR from window k on */
#include "transfer_functions/abi/vorloop_tf.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef TEST_ABI_VERSION
#define TEST_ABI_VERSION VL_TF_ABI_VERSION
#endif

#define ECHO_MAX_SIZE 64u

typedef struct echo_instance {
  vl_tf_host host;
  vl_tf_port ports[2];
} echo_instance;

static vl_tf_status echo_create(const vl_tf_host* host, const char* params, const char* origin,
                                void** instance) {
  echo_instance* e;
  (void)origin;
  if (host == NULL || instance == NULL) return VL_TF_ERROR;
  if (params != NULL && strstr(params, "refuse") != NULL) {
    host->log(host->ctx, VL_TF_LOG_ERROR, "c_echo: parameter 'refuse' given");
    return VL_TF_ERROR;
  }
  e = (echo_instance*)malloc(sizeof *e);
  if (e == NULL) return VL_TF_ERROR;
  e->host = *host;
  e->ports[0].name = "in";
  e->ports[0].type_name = "vorloop::test::Bytes";
  e->ports[0].direction = VL_TF_INPUT;
  e->ports[0].max_size = 0;
  e->ports[1].name = "out";
  e->ports[1].type_name = "vorloop::test::Bytes";
  e->ports[1].direction = VL_TF_OUTPUT;
  e->ports[1].max_size = ECHO_MAX_SIZE;
  *instance = e;
  return VL_TF_OK;
}

static vl_tf_status echo_get_ports(void* instance, const vl_tf_port** ports, size_t* n_ports) {
  echo_instance* e = (echo_instance*)instance;
  *ports = e->ports;
  *n_ports = 2;
  return VL_TF_OK;
}

static vl_tf_status echo_step(void* instance, const vl_tf_step_io* io) {
  echo_instance* e = (echo_instance*)instance;
  if (io->n_inputs != 1 || io->n_outputs != 1) return VL_TF_ERROR;
#ifdef TEST_FAIL_AT_WINDOW
  if (io->window >= TEST_FAIL_AT_WINDOW) {
    char text[96];
    snprintf(text, sizeof text, "c_echo: sensor value out of range in window %llu",
             (unsigned long long)io->window);
    e->host.log(e->host.ctx, VL_TF_LOG_ERROR, text);
    return VL_TF_ERROR;
  }
#endif
  if (io->inputs[0].size > io->outputs[0].capacity) {
    e->host.log(e->host.ctx, VL_TF_LOG_ERROR, "c_echo: input larger than the output buffer");
    return VL_TF_ERROR;
  }
  if (io->inputs[0].size > 0) memcpy(io->outputs[0].data, io->inputs[0].data, io->inputs[0].size);
  io->outputs[0].size = io->inputs[0].size;
  return VL_TF_OK;
}

static void echo_destroy(void* instance) { free(instance); }

static const vl_tf_plugin echo_table = {
    TEST_ABI_VERSION, sizeof(vl_tf_plugin), "org.vorloop.test.c_echo",
    "0.1.0",          echo_create,          echo_get_ports,
    echo_step,        echo_destroy};

VL_TF_EXPORT const vl_tf_plugin* vl_tf_entry(uint32_t host_abi_version) {
  (void)host_abi_version; /* answers any host, so that the host's own check is what is tested */
  return &echo_table;
}
