/* A shared library that is not a TF plugin (no vl_tf_entry). */
int vl_tf_not_the_entry(void) { return 1; }
