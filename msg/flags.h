/* flags: bit masks and event codes carried in the hil_*_t messages. */
#ifndef HIL_MSG_FLAGS_H
#define HIL_MSG_FLAGS_H

/* hil_cmd_t.flags */
#define HIL_CMD_CLIPPED 0x1 /* ADC input beyond +-10 V, clipped */
#define HIL_CMD_HELD 0x2    /* no fresh command this frame, last value held */

/* hil_drive_t.faults and hil_fb_t.flags: which fault acted on this frame */
#define HIL_FAULT_COLLISION 0x01    /* drive force forced to zero */
#define HIL_FAULT_SATURATION 0x02   /* drive output limited */
#define HIL_FAULT_ENC_LOSS 0x04     /* encoder signals lost: counts held */
#define HIL_FAULT_DELAY 0x08        /* linear-scale signal delayed */
#define HIL_FAULT_NOISE 0x10        /* Gaussian noise on the feedback */
#define HIL_FAULT_DROPOUT 0x20      /* feedback sample dropped, last value repeated */
#define HIL_FAULT_STUCK 0x40        /* feedback stuck at a value */
#define HIL_FAULT_DRIVE_OFF 0x80    /* drive disabled (enable line or NMT stop) */

/* hil_state_t.flags */
#define HIL_STATE_STUCK 0x1   /* static friction holds the axis */
#define HIL_STATE_END_LO 0x2  /* at the lower end stop */
#define HIL_STATE_END_HI 0x4  /* at the upper end stop */

/* hil_fb_t.flags, in addition to the HIL_FAULT_* feedback bits */
#define HIL_FB_OVERSPEED 0x100 /* encoder edge rate above the interface limit */

/* hil_event_t.code */
enum hil_event_code {
    HIL_EV_FAULT = 1,       /* a fault switched on/off; value = magnitude */
    HIL_EV_KILL = 2,        /* controller killed the loop; value = following error [m] */
    HIL_EV_OVERRUN = 3,     /* a participant missed its deadline; value = ticks late */
    HIL_EV_RESTART = 4,     /* a daemon was restarted by the supervisor; value = pid */
    HIL_EV_TAP_LOST = 5,    /* a tap was overrun; value = samples lost */
    HIL_EV_END_STOP = 6,    /* the table hit an end stop; value = position [m] */
    HIL_EV_DRIVE = 7,       /* drive enabled (on) / disabled (off) */
    HIL_EV_IO = 8,          /* I/O driver condition (link down/up, malformed frames) */
    HIL_EV_OVERSPEED = 9,   /* encoder edge-rate limit exceeded */
    HIL_EV_INFO = 10,       /* anything else worth a line in the log */
    HIL_EV_RESUMED = 11,    /* a restarted daemon resumed from its checkpoint; value = pid */
    HIL_EV_END = 12,        /* the controller ended the run after this tick (shm_clock_end_at);
                               the log ends here, before end_tick */
};

#endif
