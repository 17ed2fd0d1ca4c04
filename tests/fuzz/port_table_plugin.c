/* A TF plugin for the port-table fuzz target: its ports are whatever its params text says, one
 * port per line "NAME TYPE DIRECTION MAX_SIZE" (fields separated by one space; a missing field is
 * NULL or 0, so the host sees every kind of table, including broken ones). */
#include <stdlib.h>
#include <string.h>

#include "transfer_functions/abi/vorloop_tf.h"

enum { kMaxPorts = 64 };

typedef struct {
  char* text; /* the params, split in place */
  vl_tf_port ports[kMaxPorts];
  size_t n;
} instance;

static vl_tf_status create(const vl_tf_host* host, const char* params, const char* origin,
                           void** out) {
  (void)host;
  (void)origin;
  instance* in = calloc(1, sizeof *in);
  if (in == NULL) return VL_TF_ERROR;
  in->text = strdup(params != NULL ? params : "");
  if (in->text == NULL) {
    free(in);
    return VL_TF_ERROR;
  }
  for (char* line = in->text; line != NULL && *line != '\0' && in->n < kMaxPorts;) {
    char* next = strchr(line, '\n');
    if (next != NULL) *next++ = '\0';
    vl_tf_port* p = &in->ports[in->n++];
    char* field[4] = {NULL, NULL, NULL, NULL};
    int f = 0;
    for (char* c = line; f < 4;) {
      field[f++] = c;
      c = strchr(c, ' ');
      if (c == NULL) break;
      *c++ = '\0';
    }
    p->name = field[0];
    p->type_name = field[1];
    p->direction = field[2] != NULL ? (int32_t)strtol(field[2], NULL, 10) : 0;
    p->max_size = field[3] != NULL ? (uint32_t)strtoul(field[3], NULL, 10) : 0;
    line = next;
  }
  *out = in;
  return VL_TF_OK;
}

static vl_tf_status get_ports(void* self, const vl_tf_port** ports, size_t* n) {
  instance* in = self;
  *ports = in->ports;
  *n = in->n;
  return VL_TF_OK;
}

static vl_tf_status step(void* self, const vl_tf_step_io* io) {
  (void)self;
  for (size_t i = 0; i < io->n_outputs; ++i) io->outputs[i].size = 0;
  return VL_TF_OK;
}

static void destroy(void* self) {
  instance* in = self;
  free(in->text);
  free(in);
}

static const vl_tf_plugin kTable = {VL_TF_ABI_MAKE_VERSION(1, 0),
                                    VL_TF_PLUGIN_SIZE_1_0,
                                    "org.vorloop.tf.fuzz_port_table",
                                    "1.0.0",
                                    create,
                                    get_ports,
                                    step,
                                    destroy,
                                    NULL};

VL_TF_EXPORT const vl_tf_plugin* vl_tf_entry(uint32_t host_abi_major) {
  return host_abi_major == 1 ? &kTable : NULL;
}
