# cmake -DFILE=<stem>TypeObject.cxx -DSTEM=<stem> -P register_types_once.cmake
#
# fastddsgen 2.3 -typeobject makes every constructor of every generated type call
# register<stem>Types(), which re-adds all TypeObjects of the IDL file to Fast DDS's
# TypeObjectFactory each time (no once-guard): measured 14 us per default-constructed message and
# 28 us per std::swap of a BrainStepResult here, i.e. ~100 us per lockstep window in the transport
# alone. This rewrites the generated function so that the registration runs exactly once per
# process (std::call_once); the TypeObjects registered are the same. Fails loudly if the generated
# code does not have the expected shape (e.g. another fastddsgen version).
file(READ ${FILE} text)
set(signature "void register${STEM}Types()\n{")
string(FIND "${text}" "${signature}" at)
if(at EQUAL -1)
  message(FATAL_ERROR "${FILE}: '${signature}' not found; fastddsgen output changed, "
                      "update idl/register_types_once.cmake")
endif()
string(REPLACE "${signature}" "static void vl_register_${STEM}_types_once()\n{" text "${text}")
string(APPEND text "\n\n// Added by idl/register_types_once.cmake: register the TypeObjects once per process.\n"
                   "#include <mutex>\n"
                   "void register${STEM}Types()\n{\n"
                   "    static std::once_flag once;\n"
                   "    std::call_once(once, vl_register_${STEM}_types_once);\n}\n")
file(WRITE ${FILE} "${text}")
