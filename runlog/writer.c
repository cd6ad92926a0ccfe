#include "runlog/writer.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

int runlog_writer_init(struct runlog_writer *w, size_t buflen, struct hb_err *e)
{
    memset(w, 0, sizeof *w);
    w->buflen = buflen;
    if (!(w->buf = malloc(buflen)))
        return hb_err_set(e, -ENOMEM, "out of memory");
    return 0;
}

int runlog_writer_create(struct runlog_writer *w, const char *path, struct hb_err *e)
{
    errno = 0;
    if (!(w->log = lcm_eventlog_create(path, "w"))) {
        w->write_errno = errno ? errno : EIO;
        return hb_err_set(e, -w->write_errno, "cannot open %s for writing: %s", path,
                          strerror(w->write_errno));
    }
    w->written = 0;
    return 0;
}

int runlog_write(struct runlog_writer *w, const struct hil_msg_type *t, const char *channel,
                 const void *msg, int64_t ts_us)
{
    if (!channel)
        channel = t->channel;
    int n = t->encoded_size(msg);
    if ((size_t)n > w->buflen)
        return -ENOMEM;
    n = t->encode(w->buf, (int)w->buflen, msg);
    if (n < 0)
        return -EINVAL;
    lcm_eventlog_event_t ev = {0};
    ev.timestamp = ts_us;
    ev.channel = (char *)channel;
    ev.channellen = (int32_t)strlen(channel);
    ev.data = w->buf;
    ev.datalen = n;
    /* fwrite's errno: the stream's buffer went to the file and failed. */
    errno = 0;
    if (lcm_eventlog_write_event(w->log, &ev) < 0) {
        w->write_errno = errno ? errno : EIO;
        return -EIO;
    }
    w->written += 28 + ev.channellen + ev.datalen;
    return n;
}

int64_t runlog_flushed_size(lcm_eventlog_t *log, const char *path)
{
    struct stat st;
    errno = 0;
    if (fflush(log->f) != 0)
        return errno ? -errno : -EIO;
    return stat(path, &st) < 0 ? -errno : st.st_size;
}

void runlog_writer_close(struct runlog_writer *w)
{
    if (w->log)
        lcm_eventlog_destroy(w->log);
    w->log = NULL;
    free(w->buf);
    w->buf = NULL;
}
