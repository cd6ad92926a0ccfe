#include <stdio.h>
#include "hil/hil.h"
int hil_cmd_doctor(int argc, char **argv) { (void)argc; (void)argv; fprintf(stderr, "hil doctor: not built yet\n"); return 1; }
