/* node_run: a stage (node/stage.h) as a bench daemon, its ports on the rings. */
#include "node/stage.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "node/cli.h"
#include "node/daemon.h"
#include "node/node.h"

struct port {
    bool input;
    struct node_in in;
    struct node_out out;
};

struct dio {
    struct stage_io io; /* first: the stage's io is the dio */
    struct node n;
    struct port port[STAGE_MAX_PORTS];
    int nport;
};

static struct dio *dio_of(struct stage_io *io)
{
    return (struct dio *)io;
}

static int open_port(struct stage_io *io, const char *ring, bool input, struct hb_err *e)
{
    struct dio *d = dio_of(io);
    if (d->nport == STAGE_MAX_PORTS)
        return hb_err_set(e, -ENOSPC, "%s: more than %d ports", io->name, STAGE_MAX_PORTS);
    struct port *p = &d->port[d->nport];
    p->input = input;
    int rc = input ? node_input(&d->n, &p->in, ring, e) : node_output(&d->n, &p->out, ring, e);
    return rc < 0 ? rc : d->nport++;
}

static int d_input(struct stage_io *io, const char *ring, struct hb_err *e)
{
    return open_port(io, ring, true, e);
}

static int d_output(struct stage_io *io, const char *ring, struct hb_err *e)
{
    return open_port(io, ring, false, e);
}

static int d_read(struct stage_io *io, int port, int64_t k, void *msg)
{
    struct dio *d = dio_of(io);
    return node_read(&d->n, &d->port[port].in, k, msg);
}

static int d_read_latest(struct stage_io *io, int port, void *msg, int64_t *tick)
{
    struct dio *d = dio_of(io);
    return node_read_latest(&d->n, &d->port[port].in, msg, tick);
}

static int d_publish(struct stage_io *io, int port, int64_t k, const void *msg)
{
    struct dio *d = dio_of(io);
    return node_publish(&d->n, &d->port[port].out, k, msg);
}

static void d_event(struct stage_io *io, int64_t k, int code, bool on, double value,
                    const char *text)
{
    node_event(&dio_of(io)->n, k, code, on, value, "%s", text);
}

static void *d_scratch(struct stage_io *io, const char *name, uint32_t size, struct hb_err *e)
{
    return node_scratch(&dio_of(io)->n, name, size, e);
}

static const struct stage_io_ops dio_ops = {d_input,   d_output, d_read,   d_read_latest,
                                            d_publish, d_event,  d_scratch};

int node_run(struct stage *st, const struct node_run_cfg *cfg)
{
    const struct stage_ops *ops = st->ops;
    const char *name = st->name ? st->name : ops->name;
    static struct dio d; /* one stage a process */
    struct hb_err e = {0};
    daemon_signals();
    d.io.ops = &dio_ops;
    d.io.name = name;
    d.io.node = &d.n;
    int rc = node_open(&d.n, name, cfg->instance, &daemon_stop, &e);
    if (rc == 0) {
        d.io.lockstep = d.n.lockstep;
        d.io.end_tick = d.n.end_tick;
        d.io.horizon = d.n.horizon;
        d.io.frame_hz = d.n.frame_hz;
        d.io.plant_hz = d.n.plant_hz;
        rc = ops->init(st, cfg->s, &d.io, &e);
    }
    if (rc < 0) {
        fprintf(stderr, "%s: %s\n", name, e.msg);
        return 1;
    }
    node_set_head(&d.n, ops->head);
    if (cfg->s)
        cli_setup_node(cfg->s, &d.n, name, ops->cpu);
    if (cfg->wait_set)
        node_set_wait(&d.n, cfg->wait, cfg->spin_ns);
    int64_t k = node_restore(&d.n, st->state, st->state_size, &e);
    if (k < 0) {
        fprintf(stderr, "%s: %s\n", name, e.msg);
        return 1;
    }
    d.io.restarted = d.n.restarted;
    d.io.first_tick = k;
    if (ops->load)
        ops->load(st->self, &d.io);
    if (cfg->started)
        cfg->started(cfg->arg);
    long ran = 0;
    rc = 0;
    for (; (k = node_next(&d.n, k)) >= 0; k = d.n.batch_last + 1) {
        for (int p = 0; p < ops->npaths && rc >= 0; p++)
            rc = ops->path[p](st->self, &d.io, k, d.n.batch_last);
        if (rc < 0)
            break;
        if (ops->save)
            ops->save(st->self);
        node_commit(&d.n, st->state, d.n.batch_last);
        ran += d.n.batch_last - k + 1;
        if (cfg->ticks > 0 && ran >= cfg->ticks)
            break;
    }
    if (cfg->stopping)
        cfg->stopping(cfg->arg);
    node_close(&d.n);
    if (ops->close)
        ops->close(st->self);
    /* A corrupt ring stays corrupt: a restart would read the same slot. */
    if (rc == -EPROTO && d.n.err[0])
        return daemon_fatal(name, d.n.err);
    if (rc < 0 && rc != -ECANCELED && !daemon_stop) {
        fprintf(stderr, "%s: %s\n", name, strerror(-rc));
        return 1;
    }
    return 0;
}
