/* hil/lcncconf.h, the run's copy of a LinuxCNC configuration, read back with
 * LinuxCNC's own INI reader: inivar(1), the tool LinuxCNC's scripts read their INI
 * with (its IniFile class, as milltask and halcmd read it). What is checked:
 * - a set entry replaces the first line of its key, a later set of the key wins, one
 *   missing from its section is added to that section, one of a missing section
 *   gets the section; an added entry is one more line (HALFILE, in order);
 * - the file's own [HILBENCH] is dropped, the bench's written;
 * - paths: a bare name stays (and lcncconf_files lists it for the copy), a relative
 *   path with a directory becomes absolute against the configuration's directory,
 *   LIB: and absolute paths stay, each relative directory of SUBROUTINE_PATH is made
 *   absolute;
 * - the comments the copy adds never become part of a value. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "hil/lcncconf.h"
#include "tests/check.h"

static char dir[128], copy_path[200];

/* inivar's value of [sec] var (its num-th line), or NULL when it has none. */
static const char *inivar(const char *sec, const char *var, int num)
{
    static char out[1024];
    char cmd[600];
    snprintf(cmd, sizeof cmd, "inivar -ini %s -sec %s -var %s -num %d 2>/dev/null", copy_path,
             sec, var, num);
    FILE *f = popen(cmd, "r");
    if (!f)
        return NULL;
    size_t n = fread(out, 1, sizeof out - 1, f);
    int st = pclose(f);
    out[n] = 0;
    if (!WIFEXITED(st) || WEXITSTATUS(st) != 0)
        return NULL;
    if (n && out[n - 1] == '\n')
        out[n - 1] = 0;
    return out;
}

static int collect(void *arg, const char *section, const char *key, const char *name)
{
    char *list = arg;
    size_t o = strlen(list);
    snprintf(list + o, 512 - o, "%s%s.%s=%s", o ? " " : "", section, key, name);
    return 0;
}

#define CHECK_VAL(sec, var, num, want)                                                         \
    do {                                                                                       \
        const char *got_ = inivar(sec, var, num);                                              \
        CHECK(got_ && !strcmp(got_, want), "[%s] %s (%d): '%s', not '%s'", sec, var, num,      \
              got_ ? got_ : "(none)", want);                                                   \
    } while (0)

int main(void)
{
    snprintf(dir, sizeof dir, "/tmp/test_lcncconf.%d", (int)getpid());
    snprintf(copy_path, sizeof copy_path, "%s/copy.ini", dir);
    static const char src[] =
        "# a machine's configuration\n"
        "[EMC]\n"
        "VERSION = 1.1\n"
        "[EMCMOT]\n"
        "SERVO_PERIOD = 1000000\n"
        "SERVO_PERIOD = 5\n"
        "[HAL]\n"
        "HALFILE = core.hal\n"
        "HALFILE = LIB:basic_sim.tcl\n"
        "HALFILE = sub/extra.hal\n"
        "POSTGUI_HALFILE = /abs/post.hal\n"
        "[RS274NGC]\n"
        "SUBROUTINE_PATH = subs:/usr/share/subs:../more\n"
        "[HILBENCH]\n"
        "INSTANCE = someone-elses\n"
        "PROGRAM = /etc/passwd\n"
        "[AXIS_X]\n"
        "MIN_LIMIT = -1\n"
        "[EMCIO]\n"
        "TOOL_TABLE = tool.tbl\n";

    CHECK_CASE("LinuxCNC's inivar reads the copy as the bench set it") {
        char mk[200];
        snprintf(mk, sizeof mk, "mkdir -p %s", dir);
        CHECK(system(mk) == 0, "%s", mk);
        CHECK(system("command -v inivar >/dev/null") == 0,
              "no inivar: LinuxCNC is not installed (scripts/deps.sh installs linuxcnc-uspace)");
        struct lcncconf c = {0};
        struct hb_err e = {0};
        int rc = lcncconf_set(&c, "EMCMOT", "SERVO_PERIOD", "the bench's servo cycle", "%d", 200000);
        rc |= lcncconf_set(&c, "AXIS_X", "MAX_VELOCITY", "the scenario", "%g", 5.0);
        rc |= lcncconf_set(&c, "TRAJ", "MAX_LINEAR_VELOCITY", "the scenario", "%g", 9.0);
        rc |= lcncconf_set(&c, "TRAJ", "MAX_LINEAR_VELOCITY", "the scenario, later", "%g", 10.0);
        rc |= lcncconf_add(&c, "HAL", "HALFILE", "the bench's HAL file", "hilbench.hal");
        rc |= lcncconf_set(&c, "HILBENCH", "INSTANCE", "hil run", "%s", "hil");
        CHECK(rc == 0, "setting entries: %d", rc);
        char *out = lcncconf_rewrite(src, &c, "/cfg/dir", &e);
        CHECK(out != NULL, "%s", e.msg);
        FILE *f = out ? fopen(copy_path, "w") : NULL;
        CHECK(f && fputs(out, f) >= 0 && fclose(f) == 0, "writing %s", copy_path);

        CHECK_VAL("EMCMOT", "SERVO_PERIOD", 1, "200000");
        CHECK_VAL("EMCMOT", "SERVO_PERIOD", 2, "5"); /* only the first line is the set one */
        CHECK_VAL("EMC", "VERSION", 1, "1.1");
        CHECK_VAL("AXIS_X", "MIN_LIMIT", 1, "-1");
        CHECK_VAL("AXIS_X", "MAX_VELOCITY", 1, "5");
        CHECK_VAL("TRAJ", "MAX_LINEAR_VELOCITY", 1, "10");
        CHECK(inivar("TRAJ", "MAX_LINEAR_VELOCITY", 2) == NULL, "the overridden set was written");
        CHECK_VAL("HAL", "HALFILE", 1, "core.hal");
        CHECK_VAL("HAL", "HALFILE", 2, "LIB:basic_sim.tcl");
        CHECK_VAL("HAL", "HALFILE", 3, "/cfg/dir/sub/extra.hal");
        CHECK_VAL("HAL", "HALFILE", 4, "hilbench.hal");
        CHECK_VAL("HAL", "POSTGUI_HALFILE", 1, "/abs/post.hal");
        CHECK_VAL("RS274NGC", "SUBROUTINE_PATH", 1, "/cfg/dir/subs:/usr/share/subs:/cfg/dir/../more");
        CHECK_VAL("EMCIO", "TOOL_TABLE", 1, "tool.tbl");
        CHECK_VAL("HILBENCH", "INSTANCE", 1, "hil");
        CHECK(inivar("HILBENCH", "INSTANCE", 2) == NULL, "the file's own [HILBENCH] INSTANCE stayed");
        CHECK(inivar("HILBENCH", "PROGRAM", 1) == NULL, "the file's own [HILBENCH] PROGRAM stayed");

        char v[64];
        lcncconf_get(out ? out : "", "EMCMOT", "SERVO_PERIOD", v, sizeof v);
        CHECK(!strcmp(v, "200000"), "lcncconf_get: '%s'", v);
        lcncconf_get(out ? out : "", "EMCMOT", "BASE_PERIOD", v, sizeof v);
        CHECK(!v[0], "lcncconf_get of a missing key: '%s'", v);
        /* The files to copy beside the copy: bare names, read from the configuration's
         * directory. */
        char list[512] = "";
        lcncconf_files(src, collect, list);
        CHECK(!strcmp(list, "HAL.HALFILE=core.hal EMCIO.TOOL_TABLE=tool.tbl"), "files: %s", list);
        free(out);
    }

    char rm[200];
    snprintf(rm, sizeof rm, "rm -rf %s", dir);
    if (system(rm) != 0)
        fprintf(stderr, "could not remove %s\n", dir);
    return check_done();
}
