/* A TF plugin whose input port "joint_state" claims a type that no participant publishes
 * (vorloop::msg::ImuState): the orchestrator must refuse to bind it, naming the plugin, the port,
 * its type and the types the participants do publish. */
#include "transfer_functions/abi/vorloop_tf.h"

#include <stddef.h>

static const vl_tf_port kPorts[2] = {
    {"joint_state", "vorloop::msg::ImuState", VL_TF_INPUT, 0},
    {"commands", "vorloop::msg::JointCommands", VL_TF_OUTPUT, 256},
};
static int kInstance;

static vl_tf_status wp_create(const vl_tf_host* host, const char* params, const char* origin,
                              void** instance) {
  (void)host;
  (void)params;
  (void)origin;
  *instance = &kInstance;
  return VL_TF_OK;
}
static vl_tf_status wp_get_ports(void* instance, const vl_tf_port** ports, size_t* n) {
  (void)instance;
  *ports = kPorts;
  *n = 2;
  return VL_TF_OK;
}
static vl_tf_status wp_step(void* instance, const vl_tf_step_io* io) {
  (void)instance;
  (void)io;
  return VL_TF_ERROR;
}
static void wp_destroy(void* instance) { (void)instance; }

static const vl_tf_plugin kTable = {VL_TF_ABI_VERSION,
                                    sizeof(vl_tf_plugin),
                                    "org.vorloop.test.wrong_port_type",
                                    "0.1.0",
                                    wp_create,
                                    wp_get_ports,
                                    wp_step,
                                    wp_destroy};

VL_TF_EXPORT const vl_tf_plugin* vl_tf_entry(uint32_t host_abi_version) {
  (void)host_abi_version;
  return &kTable;
}
