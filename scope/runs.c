#include "scope/runs.h"

#include <dirent.h>
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

struct found {
    char (*path)[PATH_MAX];
    int n;
};

static const char *const mimes[][2] = {
    {".html", "text/html; charset=utf-8"}, {".js", "text/javascript; charset=utf-8"},
    {".mjs", "text/javascript; charset=utf-8"}, {".css", "text/css; charset=utf-8"},
    {".png", "image/png"},                 {".svg", "image/svg+xml"},
    {".json", "application/json"},         {".csv", "text/csv; charset=utf-8"},
    {".lcm", "application/octet-stream"},  {".ini", "text/plain; charset=utf-8"},
    {".txt", "text/plain; charset=utf-8"}, {".log", "text/plain; charset=utf-8"},
    {".md", "text/plain; charset=utf-8"},  {".map", "application/json"},
};

const char *runs_mime(const char *name)
{
    const char *dot = strrchr(name, '.');
    if (!dot)
        return NULL;
    for (size_t i = 0; i < sizeof mimes / sizeof mimes[0]; i++)
        if (!strcmp(dot, mimes[i][0]))
            return mimes[i][1];
    return NULL;
}

static int has(const char *dir, const char *name)
{
    char p[2 * PATH_MAX];
    if (snprintf(p, sizeof p, "%s/%s", dir, name) >= (int)sizeof p)
        return 0;
    struct stat st;
    return stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

/* A folder of measured data: any CSV. */
static int has_csv(const char *dir)
{
    DIR *d = opendir(dir);
    if (!d)
        return 0;
    struct dirent *de;
    int found = 0;
    while (!found && (de = readdir(d))) {
        size_t n = strlen(de->d_name);
        found = de->d_name[0] != '.' && n > 4 && !strcmp(de->d_name + n - 4, ".csv");
    }
    closedir(d);
    return found;
}

static int cmp_path(const void *a, const void *b)
{
    return strcmp((const char *)a, (const char *)b);
}

static int walk(const char *root, const char *rel, int depth, struct found *f)
{
    char dir[PATH_MAX];
    snprintf(dir, sizeof dir, "%s%s%s", root, rel[0] ? "/" : "", rel);
    if (rel[0] && (has(dir, "run.lcm") || has(dir, "summary.json") || has(dir, "doctor.json") ||
                   has(dir, "sweep.json") || has_csv(dir))) {
        if (f->n == RUNS_MAX)
            return 0;
        void *p = realloc(f->path, (size_t)(f->n + 1) * sizeof *f->path);
        if (!p)
            return -ENOMEM;
        f->path = p;
        snprintf(f->path[f->n++], PATH_MAX, "%s", rel);
    }
    if (depth == RUNS_DEPTH)
        return 0;
    DIR *d = opendir(dir);
    if (!d)
        return 0;
    struct dirent *de;
    int rc = 0;
    while ((de = readdir(d)) && rc == 0) {
        if (de->d_name[0] == '.')
            continue;
        char sub[PATH_MAX + 300];
        snprintf(sub, sizeof sub, "%s/%s", dir, de->d_name);
        struct stat st;
        if (stat(sub, &st) < 0 || !S_ISDIR(st.st_mode))
            continue;
        char srel[PATH_MAX];
        if (snprintf(srel, sizeof srel, "%s%s%s", rel, rel[0] ? "/" : "", de->d_name) >=
            (int)sizeof srel)
            continue;
        rc = walk(root, srel, depth + 1, f);
    }
    closedir(d);
    return rc;
}

/* A JSON file we wrote ourselves, embedded as it is when it looks like one object. */
static void embed(struct jbuf *out, const char *dir, const char *name, const char *key)
{
    char p[PATH_MAX + 64];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    FILE *f = fopen(p, "r");
    if (!f)
        return;
    static char buf[RUNS_JSON_MAX + 1];
    size_t n = fread(buf, 1, RUNS_JSON_MAX + 1, f);
    fclose(f);
    if (n > RUNS_JSON_MAX)
        return;
    buf[n] = 0;
    char *s = buf, *e = buf + n;
    while (s < e && (*s == ' ' || *s == '\n' || *s == '\t' || *s == '\r'))
        s++;
    while (e > s && (e[-1] == ' ' || e[-1] == '\n' || e[-1] == '\t' || e[-1] == '\r'))
        e--;
    if (e - s < 2 || *s != '{' || e[-1] != '}' || memchr(s, 0, (size_t)(e - s)))
        return;
    *e = 0;
    jbuf_printf(out, ",\"%s\":%s", key, s);
}

static void one(struct jbuf *out, const char *root, const char *rel)
{
    char dir[PATH_MAX + 8];
    snprintf(dir, sizeof dir, "%s/%s", root, rel);
    struct stat st;
    long long mtime = stat(dir, &st) == 0 ? (long long)st.st_mtime : 0;
    jbuf_printf(out, "{\"path\":");
    jbuf_str(out, rel, PATH_MAX);
    jbuf_printf(out, ",\"kinds\":[");
    int k = 0;
    if (has(dir, "run.lcm") || has(dir, "summary.json"))
        jbuf_printf(out, "%s\"run\"", k++ ? "," : "");
    if (has(dir, "doctor.json"))
        jbuf_printf(out, "%s\"doctor\"", k++ ? "," : "");
    if (has(dir, "sweep.json"))
        jbuf_printf(out, "%s\"sweep\"", k++ ? "," : "");
    if (has_csv(dir))
        jbuf_printf(out, "%s\"data\"", k++ ? "," : "");
    jbuf_printf(out, "],\"mtime\":%lld,\"files\":[", mtime);
    DIR *d = opendir(dir);
    char names[RUNS_FILES][256];
    int n = 0;
    if (d) {
        struct dirent *de;
        while ((de = readdir(d)) && n < RUNS_FILES) {
            if (de->d_name[0] == '.' || !runs_mime(de->d_name) || !has(dir, de->d_name))
                continue;
            snprintf(names[n++], sizeof names[0], "%s", de->d_name);
        }
        closedir(d);
    }
    qsort(names, (size_t)n, sizeof names[0], cmp_path);
    for (int i = 0; i < n; i++) {
        if (i)
            jbuf_printf(out, ",");
        jbuf_str(out, names[i], sizeof names[i]);
    }
    jbuf_printf(out, "]");
    embed(out, dir, "summary.json", "summary");
    embed(out, dir, "doctor.json", "doctor");
    embed(out, dir, "sweep.json", "sweep");
    jbuf_printf(out, "}");
}

int runs_list(const char *root, struct jbuf *out, struct hb_err *e)
{
    struct stat st;
    if (stat(root, &st) < 0 || !S_ISDIR(st.st_mode))
        return hb_err_set(e, -ENOENT, "%s: no such folder", root);
    struct found f = {0};
    int rc = walk(root, "", 0, &f);
    if (rc < 0) {
        free(f.path);
        return hb_err_set(e, rc, "out of memory listing %s", root);
    }
    qsort(f.path, (size_t)f.n, sizeof *f.path, cmp_path);
    jbuf_printf(out, "[");
    for (int i = 0; i < f.n; i++) {
        if (i)
            jbuf_printf(out, ",");
        one(out, root, f.path[i]);
    }
    jbuf_printf(out, "]");
    free(f.path);
    return out->oom ? hb_err_set(e, -ENOMEM, "out of memory listing %s", root) : 0;
}

int runs_resolve(const char *root, const char *rel, char *out, size_t len)
{
    if (!rel[0] || rel[0] == '/')
        return -EINVAL;
    /* Every component: not empty, not hidden (which covers . and ..). */
    for (const char *c = rel; *c;) {
        if (*c == '/' || *c == '.')
            return -EINVAL;
        const char *slash = strchr(c, '/');
        if (!slash)
            break;
        c = slash + 1;
    }
    if (strstr(rel, "\\"))
        return -EINVAL;
    char want[PATH_MAX * 2], rroot[PATH_MAX], rfile[PATH_MAX];
    if (snprintf(want, sizeof want, "%s/%s", root, rel) >= (int)sizeof want)
        return -ENAMETOOLONG;
    if (!realpath(root, rroot))
        return -ENOENT;
    if (!realpath(want, rfile))
        return -ENOENT;
    size_t n = strlen(rroot);
    if (strncmp(rfile, rroot, n) || (rfile[n] != '/' && rfile[n] != 0))
        return -EINVAL; /* a link out of the folder */
    struct stat st;
    if (stat(rfile, &st) < 0 || !S_ISREG(st.st_mode))
        return -ENOENT;
    if (strlen(rfile) >= len)
        return -ENAMETOOLONG;
    strcpy(out, rfile);
    return 0;
}
