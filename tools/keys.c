/* keys: the scenario key reference (docs/keys.md) on stdout, from the table hil run
 * checks scenarios with: `make keys` writes docs/keys.md, tests/test_keys.sh checks it
 * is current. */
#include <stdio.h>

#include "scenario/scenario.h"

int main(void)
{
    scenario_keys_write(stdout);
    return fflush(stdout) == 0 && !ferror(stdout) ? 0 : 1;
}
