/* writer: run.lcm's records as logd writes them, beside the reader (runlog/runlog.h)
 * that reads them back. A record is LCM's event-log record, as lcm_eventlog_write_event
 * writes it and lcm-logplayer reads it: a 28-byte header (sync word, event number,
 * timestamp, channel length, data length), the channel name, and one message in LCM's
 * encoding (msg/msg.h's types).
 *
 * The writer counts the bytes of the whole records it handed to the stream, so that a
 * checkpoint can name where they end and a resumed log be cut back to it (logd's
 * resume), and checks that the file holds exactly that many once flushed: a full disk
 * shows as a short file, which glibc's buffered stream does not report by itself.
 *
 *     struct runlog_writer w;
 *     if (runlog_writer_init(&w, 4096, &e) < 0 || runlog_writer_create(&w, "run.lcm", &e) < 0)
 *         die(e.msg);
 *     runlog_write(&w, &hil_msg_types[HIL_MSG_BENCH], NULL, &bench, ts_us);
 *     if (runlog_flushed_size(w.log, "run.lcm") != w.written) ...   // short: the disk
 *     runlog_writer_close(&w);
 */
#ifndef HIL_RUNLOG_WRITER_H
#define HIL_RUNLOG_WRITER_H

#include <lcm/eventlog.h>
#include <stddef.h>
#include <stdint.h>

#include "common/err.h"
#include "msg/msg.h"

struct runlog_writer {
    lcm_eventlog_t *log; /* a resumed log's owner may set it, and written, itself */
    int64_t written;  /* bytes of whole records handed to the stream */
    uint8_t *buf;     /* the last record's message, encoded (for a copy to telemetry) */
    size_t buflen;
    int write_errno;  /* the errno of the last failed write, 0 when none failed */
};

/* A writer without a stream yet, with a buffer of buflen bytes for one message.
 * Returns 0 or -ENOMEM with a message. */
int runlog_writer_init(struct runlog_writer *w, size_t buflen, struct hb_err *e);

/* Creates path (emptied) for w's records. Returns 0, or negative errno with w->write_errno
 * set and a message. */
int runlog_writer_create(struct runlog_writer *w, const char *path, struct hb_err *e);

/* Encodes msg of type t and appends it as one record on channel (NULL: the type's own)
 * at timestamp ts_us. Returns the encoded length (w->buf holds the encoding), -ENOMEM
 * (larger than the buffer), -EINVAL (it does not encode), or, when the stream refused
 * the record, -EIO with w->write_errno its errno. */
int runlog_write(struct runlog_writer *w, const struct hil_msg_type *t, const char *channel,
                 const void *msg, int64_t ts_us);

/* Flushes log's stream and returns the size of path, or the negative errno of the
 * flush (why the file is short). */
int64_t runlog_flushed_size(lcm_eventlog_t *log, const char *path);

/* Closes the stream and frees the buffer. */
void runlog_writer_close(struct runlog_writer *w);

#endif
