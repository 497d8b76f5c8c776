/*
 * fake_v4l2.c: an LD_PRELOAD library that fakes ONE V4L2 capture device node, so OpenCV's real,
 * unmodified CAP_V4L2 backend can be exercised on machines without /dev/video* or kernel modules.
 *
 * Interposed: open/open64/openat/openat64/__open_2/__open64_2 (for the device path only), close,
 * ioctl, mmap/mmap64, munmap, select, poll. Everything else (and every other path / fd) goes to the
 * real libc through dlsym(RTLD_NEXT).
 *
 * The fd handed out is a real eventfd: it is readable exactly when a filled buffer waits in the
 * done queue, so the kernel's select/poll block and wake like on a real device. The poll/select
 * wrappers only add what an eventfd cannot say: POLLERR|POLLHUP after the device was unplugged,
 * POLLERR when not streaming, and never POLLOUT.
 *
 * Emulated, UVC-like: QUERYCAP (capture + streaming), ENUM_FMT / ENUM_FRAMESIZES /
 * ENUM_FRAMEINTERVALS, G/S/TRY_FMT (unsupported pixel formats fall back to the first listed one,
 * sizes snap to the nearest listed one with uvcvideo's metric), G/S_PARM (nearest listed fps,
 * EBUSY while streaming), G/S/ENUMINPUT, REQBUFS (rounded up to a minimum count; EBUSY while
 * streaming or mapped), QUERYBUF, QBUF, DQBUF (EAGAIN on an empty queue for O_NONBLOCK fds),
 * STREAMON/OFF, QUERYCTRL (incl. NEXT_CTRL), QUERYMENU, G/S_CTRL with ranges: integers are clamped
 * and rounded to the step, menus outside the range give ERANGE, missing menu items EINVAL, and a
 * manual control whose auto control is on is inactive (S_CTRL gives EACCES, as recent uvcvideo).
 * A producer thread fills queued buffers at the configured fps; when no buffer is queued the frame
 * is lost but the sequence number still advances (as uvcvideo). Timestamps: CLOCK_MONOTONIC,
 * flags TIMESTAMP_MONOTONIC | TSTAMP_SRC_SOE (or realtime / zero, see FAKE_V4L2_CLOCK).
 *
 * Frame content (luma; chroma neutral): four bands of 16 rows, each band 32 cells wide encoding a
 * 32-bit word MSB first (cell dark = 0, bright = 1): scene number, sequence number,
 * scene ^ sequence ^ 0xC0FFEE00 (check word), exposure_absolute. Rest of the image mid-grey.
 *
 * Environment:
 *   FAKE_V4L2_DEVICE        device path to fake (required), e.g. /dev/video42
 *   FAKE_V4L2_SCENE_FILE    file holding the scene number (re-read every frame; missing = 0)
 *   FAKE_V4L2_DROP_FILE     while this file exists the device is unplugged: the open fds are dead
 *                           (every ioctl ENODEV, poll POLLERR|POLLHUP), open() gives ENOENT.
 *                           Removing it "replugs" a fresh device (defaults restored).
 *   FAKE_V4L2_STALL_FILE    while this file exists no frames are produced (no error either)
 *   FAKE_V4L2_FORMATS       e.g. "YUYV,GREY" (default); supported: YUYV GREY BGR3 RGB3
 *   FAKE_V4L2_SIZES         e.g. "640x480,320x240,1280x720" (default; first = initial size)
 *   FAKE_V4L2_FPS           e.g. "30,15,5" (default; first = initial)
 *   FAKE_V4L2_MIN_BUFFERS   REQBUFS rounds counts up to this (default 2)
 *   FAKE_V4L2_CLOCK         monotonic (default) | realtime | zero
 *   FAKE_V4L2_MISSING_CTRLS comma list of control names the device lacks (e.g. "focus_auto")
 *   FAKE_V4L2_LOG           append one line per call on the device (used by tests)
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/eventfd.h>
#include <sys/mman.h>
#include <sys/select.h>
#include <time.h>
#include <unistd.h>

#define MAXFMT 8
#define MAXSIZE 16
#define MAXFPS 8
#define MAXBUF 32
#define MAXFD 16
#define MAXREGION 256
#define OFFSET_SHIFT 12

/* ---------------------------------------------------------------- real libc ---------------- */
static int (*real_open)(const char *, int, ...);
static int (*real_open64)(const char *, int, ...);
static int (*real_openat)(int, const char *, int, ...);
static int (*real_openat64)(int, const char *, int, ...);
static int (*real_open_2)(const char *, int);
static int (*real_open64_2)(const char *, int);
static int (*real_close)(int);
static int (*real_ioctl)(int, unsigned long, ...);
static void *(*real_mmap)(void *, size_t, int, int, int, off_t);
static void *(*real_mmap64)(void *, size_t, int, int, int, off_t);
static int (*real_munmap)(void *, size_t);
static int (*real_select)(int, fd_set *, fd_set *, fd_set *, struct timeval *);
static int (*real_poll)(struct pollfd *, nfds_t, int);
#define REAL(name, sym) \
    ((real_##name ? (void)0 : (void)(*(void **)&real_##name = dlsym(RTLD_NEXT, sym))), real_##name)

/* ---------------------------------------------------------------- configuration ------------ */
typedef struct { uint32_t w, h; } size2;
static struct {
    char device[256], scene_file[512], drop_file[512], stall_file[512], missing[512];
    uint32_t fmts[MAXFMT]; int nfmt;
    size2 sizes[MAXSIZE]; int nsize;
    uint32_t fps[MAXFPS]; int nfps;
    uint32_t min_buffers;
    int clock_mode; /* 0 monotonic, 1 realtime, 2 zero */
    int log_fd;
} cfg = { .log_fd = -1 };

/* ---------------------------------------------------------------- controls ----------------- */
typedef struct {
    uint32_t id; const char *name; uint32_t type;
    int32_t min, max, step, def; uint64_t skip_mask; uint32_t master; int32_t master_manual;
} ctrl_def;
static const ctrl_def CTRLS[] = {
    {V4L2_CID_EXPOSURE_AUTO, "exposure_auto", V4L2_CTRL_TYPE_MENU, 0, 3, 1, 3,
     (1u << 0) | (1u << 2), 0, 0},
    {V4L2_CID_EXPOSURE_ABSOLUTE, "exposure_absolute", V4L2_CTRL_TYPE_INTEGER, 3, 2047, 1, 250, 0,
     V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_MANUAL},
    {V4L2_CID_GAIN, "gain", V4L2_CTRL_TYPE_INTEGER, 0, 255, 1, 0, 0, 0, 0},
    {V4L2_CID_FOCUS_AUTO, "focus_auto", V4L2_CTRL_TYPE_BOOLEAN, 0, 1, 1, 1, 0, 0, 0},
    {V4L2_CID_FOCUS_ABSOLUTE, "focus_absolute", V4L2_CTRL_TYPE_INTEGER, 0, 250, 5, 0, 0,
     V4L2_CID_FOCUS_AUTO, 0},
    {V4L2_CID_AUTO_WHITE_BALANCE, "white_balance_temperature_auto", V4L2_CTRL_TYPE_BOOLEAN,
     0, 1, 1, 1, 0, 0, 0},
    {V4L2_CID_WHITE_BALANCE_TEMPERATURE, "white_balance_temperature", V4L2_CTRL_TYPE_INTEGER,
     2000, 6500, 1, 4000, 0, V4L2_CID_AUTO_WHITE_BALANCE, 0},
};
#define NCTRL ((int)(sizeof(CTRLS) / sizeof(CTRLS[0])))
static const char *MENU_EXPOSURE[] = {"Auto Mode", "Manual Mode", "Shutter Priority Mode",
                                      "Aperture Priority Mode"};

/* ---------------------------------------------------------------- device state ------------- */
enum { B_DEQUEUED, B_QUEUED, B_FILLING, B_DONE };
typedef struct { void *mem; size_t len; int state; struct v4l2_buffer info; } fbuf;
typedef struct { void *addr; size_t len; int mapped; int live; } region;
typedef struct { int fd, gen, nonblock; } fdrec;

static pthread_mutex_t mu = PTHREAD_MUTEX_INITIALIZER;
static pthread_cond_t cv = PTHREAD_COND_INITIALIZER;
static struct {
    int gen, present;
    struct v4l2_pix_format pix;
    uint32_t fps;
    int present_ctrl[NCTRL]; int32_t val[NCTRL];
    fbuf bufs[MAXBUF]; int nbufs, owner_fd;
    int queued[MAXBUF], nq, done[MAXBUF], nd;
    int streaming, stop, thread_alive;
    uint32_t sequence;
    uint32_t input;
} dev;
static fdrec fds[MAXFD];
static region regions[MAXREGION];

static void logf_(const char *fmt, ...) {
    if (cfg.log_fd < 0) return;
    char line[512]; struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts);
    int n = snprintf(line, sizeof line, "%ld.%06ld ", (long)ts.tv_sec, ts.tv_nsec / 1000);
    va_list ap; va_start(ap, fmt); n += vsnprintf(line + n, sizeof line - n - 1, fmt, ap); va_end(ap);
    if (n > (int)sizeof line - 2) n = sizeof line - 2;
    line[n++] = '\n';
    ssize_t unused = write(cfg.log_fd, line, n); (void)unused;
}

static int path_exists(const char *p) { return p[0] && access(p, F_OK) == 0; }

static uint32_t fourcc_of(const char *s) {
    char c[4] = {' ', ' ', ' ', ' '};
    for (int i = 0; i < 4 && s[i]; i++) c[i] = s[i];
    return v4l2_fourcc(c[0], c[1], c[2], c[3]);
}

static uint32_t bytes_per_pixel(uint32_t f) {
    if (f == V4L2_PIX_FMT_GREY) return 1;
    if (f == V4L2_PIX_FMT_BGR24 || f == V4L2_PIX_FMT_RGB24) return 3;
    return 2; /* YUYV */
}

static int fmt_supported(uint32_t f) {
    for (int i = 0; i < cfg.nfmt; i++) if (cfg.fmts[i] == f) return 1;
    return 0;
}

/* uvcvideo's metric: the listed size with the least non-overlapping area wins. */
static size2 nearest_size(uint32_t w, uint32_t h) {
    size2 best = cfg.sizes[0]; uint64_t best_d = UINT64_MAX;
    for (int i = 0; i < cfg.nsize; i++) {
        uint64_t rw = cfg.sizes[i].w, rh = cfg.sizes[i].h;
        uint64_t ov = (uint64_t)(w < rw ? w : rw) * (h < rh ? h : rh);
        uint64_t d = (uint64_t)w * h + rw * rh - 2 * ov;
        if (d < best_d) { best_d = d; best = cfg.sizes[i]; }
    }
    return best;
}

static void fill_pix(struct v4l2_pix_format *p, uint32_t f, uint32_t w, uint32_t h) {
    size2 s = nearest_size(w, h);
    memset(p, 0, sizeof *p);
    p->pixelformat = fmt_supported(f) ? f : cfg.fmts[0];
    p->width = s.w; p->height = s.h; p->field = V4L2_FIELD_NONE;
    p->bytesperline = s.w * bytes_per_pixel(p->pixelformat);
    p->sizeimage = p->bytesperline * s.h;
    p->colorspace = V4L2_COLORSPACE_SRGB;
}

static void device_reset_locked(void) {
    fill_pix(&dev.pix, cfg.fmts[0], cfg.sizes[0].w, cfg.sizes[0].h);
    dev.fps = cfg.fps[0];
    for (int i = 0; i < NCTRL; i++) {
        dev.val[i] = CTRLS[i].def;
        dev.present_ctrl[i] = !(cfg.missing[0] && strstr(cfg.missing, CTRLS[i].name));
    }
    dev.nbufs = 0; dev.owner_fd = -1; dev.nq = dev.nd = 0;
    dev.streaming = 0; dev.sequence = 0; dev.input = 0; dev.present = 1;
}

static int ctrl_index(uint32_t id) {
    for (int i = 0; i < NCTRL; i++) if (CTRLS[i].id == id && dev.present_ctrl[i]) return i;
    return -1;
}

static int ctrl_inactive(int i) {
    if (!CTRLS[i].master) return 0;
    int m = ctrl_index(CTRLS[i].master);
    return m >= 0 && dev.val[m] != CTRLS[i].master_manual;
}

static fdrec *fd_lookup(int fd) {
    if (fd < 0) return NULL;
    for (int i = 0; i < MAXFD; i++) if (fds[i].fd == fd) return &fds[i];
    return NULL;
}

static void evt_signal(int fd) { if (fd >= 0) eventfd_write(fd, 1); }
static void evt_drain(int fd) { eventfd_t v; if (fd >= 0) eventfd_read(fd, &v); }

static region *region_of(void *addr) {
    for (int i = 0; i < MAXREGION; i++) if (regions[i].addr && regions[i].addr == addr) return &regions[i];
    return NULL;
}

static void wait_producer_exit_locked(void) {
    dev.stop = 1;
    while (dev.thread_alive) pthread_cond_wait(&cv, &mu);
    dev.stop = 0;
}

/* Free the current buffer set: unmapped memory now, mapped memory at its munmap(). */
static void free_buffers_locked(void) {
    for (int i = 0; i < dev.nbufs; i++) {
        region *r = region_of(dev.bufs[i].mem);
        if (!r) continue;
        r->live = 0; /* the producer may still be filling it after an unplug: keep it then */
        if (!r->mapped && !dev.thread_alive) { REAL(munmap, "munmap")(r->addr, r->len); r->addr = NULL; }
    }
    dev.nbufs = 0; dev.nq = dev.nd = 0; dev.owner_fd = -1;
}

static int any_mapped_locked(void) {
    for (int i = 0; i < dev.nbufs; i++) {
        region *r = region_of(dev.bufs[i].mem);
        if (r && r->mapped) return 1;
    }
    return 0;
}

/* Unplug: every fd of this generation dies; buffers become orphans freed at munmap(). */
static void device_die_locked(const char *why) {
    if (!dev.present) return;
    logf_("UNPLUG (%s) gen=%d", why, dev.gen);
    for (int i = 0; i < MAXFD; i++) if (fds[i].fd >= 0 && fds[i].gen == dev.gen) evt_signal(fds[i].fd);
    dev.stop = 1; dev.streaming = 0;
    free_buffers_locked();
    dev.gen++; dev.present = 0;
    pthread_cond_broadcast(&cv);
}

static int check_unplug_locked(void) {
    if (path_exists(cfg.drop_file)) { device_die_locked("drop file"); return 1; }
    return 0;
}

/* ---------------------------------------------------------------- frame producer ---------- */
static void put_word(uint8_t *luma, uint32_t w, int word_index, uint32_t word) {
    uint32_t cell = w / 32;
    uint8_t *row = luma + (size_t)word_index * 16 * w;
    for (uint32_t x = 0; x < w; x++) {
        uint32_t bit = x / cell;
        row[x] = bit < 32 ? (((word >> (31 - bit)) & 1) ? 235 : 16) : 128;
    }
    for (int r = 1; r < 16; r++) memcpy(row + (size_t)r * w, row, w);
}

static void fill_frame(uint8_t *out, const struct v4l2_pix_format *p, uint32_t scene, uint32_t seq,
                       uint32_t exposure) {
    uint32_t w = p->width, h = p->height;
    uint8_t *luma = malloc((size_t)w * h);
    if (!luma) return;
    memset(luma, 128, (size_t)w * h);
    uint32_t words[4] = {scene, seq, scene ^ seq ^ 0xC0FFEE00u, exposure};
    for (int k = 0; k < 4 && (uint32_t)(k + 1) * 16 <= h; k++) put_word(luma, w, k, words[k]);
    size_t n = (size_t)w * h;
    if (p->pixelformat == V4L2_PIX_FMT_GREY) {
        memcpy(out, luma, n);
    } else if (p->pixelformat == V4L2_PIX_FMT_YUYV) {
        for (size_t i = 0; i < n; i++) { out[2 * i] = luma[i]; out[2 * i + 1] = 128; }
    } else {
        for (size_t i = 0; i < n; i++) out[3 * i] = out[3 * i + 1] = out[3 * i + 2] = luma[i];
    }
    free(luma);
}

static uint32_t read_scene(void) {
    if (!cfg.scene_file[0]) return 0;
    int fd = REAL(open, "open")(cfg.scene_file, O_RDONLY | O_CLOEXEC);
    if (fd < 0) return 0;
    char buf[32] = {0};
    ssize_t n = read(fd, buf, sizeof buf - 1);
    REAL(close, "close")(fd);
    return n > 0 ? (uint32_t)strtoul(buf, NULL, 10) : 0;
}

static void *producer(void *arg) {
    int gen = (int)(intptr_t)arg;
    struct timespec next; clock_gettime(CLOCK_MONOTONIC, &next);
    pthread_mutex_lock(&mu);
    for (;;) {
        long period_ns = 1000000000L / (dev.fps ? dev.fps : 30);
        pthread_mutex_unlock(&mu);
        next.tv_nsec += period_ns;
        while (next.tv_nsec >= 1000000000L) { next.tv_nsec -= 1000000000L; next.tv_sec++; }
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
        struct timespec now, stamp; clock_gettime(CLOCK_MONOTONIC, &now);
        if ((now.tv_sec - next.tv_sec) * 1000000000L + (now.tv_nsec - next.tv_nsec) > period_ns)
            next = now; /* fell behind: do not burst */
        int dropped = path_exists(cfg.drop_file), stalled = path_exists(cfg.stall_file);
        uint32_t scene = read_scene();
        if (cfg.clock_mode == 1) clock_gettime(CLOCK_REALTIME, &stamp);
        else if (cfg.clock_mode == 2) memset(&stamp, 0, sizeof stamp);
        else stamp = now;
        pthread_mutex_lock(&mu);
        if (dev.stop || dev.gen != gen || !dev.streaming) break;
        if (dropped) { device_die_locked("drop file"); break; }
        if (stalled) continue;
        uint32_t seq = dev.sequence++;
        if (dev.nq == 0) { logf_("FRAME seq=%u lost (no queued buffer)", seq); continue; }
        int idx = dev.queued[0];
        memmove(dev.queued, dev.queued + 1, sizeof(int) * --dev.nq);
        fbuf *b = &dev.bufs[idx];
        b->state = B_FILLING;
        struct v4l2_pix_format pix = dev.pix;
        int ie = ctrl_index(V4L2_CID_EXPOSURE_ABSOLUTE);
        uint32_t exposure = ie >= 0 ? (uint32_t)dev.val[ie] : 0;
        pthread_mutex_unlock(&mu);
        fill_frame(b->mem, &pix, scene, seq, exposure);
        pthread_mutex_lock(&mu);
        if (dev.stop || dev.gen != gen || !dev.streaming) break;
        b->state = B_DONE;
        b->info.bytesused = pix.sizeimage;
        b->info.sequence = seq;
        b->info.timestamp.tv_sec = stamp.tv_sec;
        b->info.timestamp.tv_usec = stamp.tv_nsec / 1000;
        b->info.flags = V4L2_BUF_FLAG_DONE |
            (cfg.clock_mode == 0 ? V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | V4L2_BUF_FLAG_TSTAMP_SRC_SOE
                                 : V4L2_BUF_FLAG_TIMESTAMP_UNKNOWN);
        dev.done[dev.nd++] = idx;
        if (dev.nd == 1) evt_signal(dev.owner_fd);
        logf_("FRAME seq=%u buf=%d scene=%u", seq, idx, scene);
        pthread_cond_broadcast(&cv);
    }
    dev.thread_alive = 0;
    pthread_cond_broadcast(&cv);
    pthread_mutex_unlock(&mu);
    return NULL;
}

/* ---------------------------------------------------------------- ioctls ------------------- */
static int ioctl_locked(fdrec *f, unsigned long req, void *arg, char *note, size_t nsz) {
    if (f->gen != dev.gen || !dev.present || check_unplug_locked()) return ENODEV;
    switch (req) {
    case VIDIOC_QUERYCAP: {
        struct v4l2_capability *c = arg; memset(c, 0, sizeof *c);
        snprintf((char *)c->driver, sizeof c->driver, "fake_v4l2");
        snprintf((char *)c->card, sizeof c->card, "armcal fake camera");
        snprintf((char *)c->bus_info, sizeof c->bus_info, "fake:%.26s", cfg.device);
        c->version = 0x060100;
        c->device_caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
        c->capabilities = c->device_caps | V4L2_CAP_DEVICE_CAPS;
        return 0;
    }
    case VIDIOC_ENUM_FMT: {
        struct v4l2_fmtdesc *d = arg;
        if (d->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || d->index >= (uint32_t)cfg.nfmt) return EINVAL;
        uint32_t idx = d->index; memset(d, 0, sizeof *d);
        d->index = idx; d->type = V4L2_BUF_TYPE_VIDEO_CAPTURE; d->pixelformat = cfg.fmts[idx];
        snprintf((char *)d->description, sizeof d->description, "%.4s", (char *)&cfg.fmts[idx]);
        return 0;
    }
    case VIDIOC_ENUM_FRAMESIZES: {
        struct v4l2_frmsizeenum *s = arg;
        if (!fmt_supported(s->pixel_format) || s->index >= (uint32_t)cfg.nsize) return EINVAL;
        s->type = V4L2_FRMSIZE_TYPE_DISCRETE;
        s->discrete.width = cfg.sizes[s->index].w; s->discrete.height = cfg.sizes[s->index].h;
        return 0;
    }
    case VIDIOC_ENUM_FRAMEINTERVALS: {
        struct v4l2_frmivalenum *v = arg;
        if (!fmt_supported(v->pixel_format) || v->index >= (uint32_t)cfg.nfps) return EINVAL;
        v->type = V4L2_FRMIVAL_TYPE_DISCRETE;
        v->discrete.numerator = 1; v->discrete.denominator = cfg.fps[v->index];
        return 0;
    }
    case VIDIOC_G_FMT: {
        struct v4l2_format *fm = arg;
        if (fm->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return EINVAL;
        fm->fmt.pix = dev.pix;
        return 0;
    }
    case VIDIOC_TRY_FMT: case VIDIOC_S_FMT: {
        struct v4l2_format *fm = arg;
        if (fm->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return EINVAL;
        uint32_t want = fm->fmt.pix.pixelformat;
        snprintf(note, nsz, "asked %.4s %ux%u", (char *)&want, fm->fmt.pix.width, fm->fmt.pix.height);
        fill_pix(&fm->fmt.pix, want, fm->fmt.pix.width, fm->fmt.pix.height);
        if (req == VIDIOC_S_FMT) {
            if (dev.streaming || dev.nbufs) return EBUSY;
            dev.pix = fm->fmt.pix;
        }
        return 0;
    }
    case VIDIOC_G_PARM: case VIDIOC_S_PARM: {
        struct v4l2_streamparm *sp = arg;
        if (sp->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return EINVAL;
        if (req == VIDIOC_S_PARM) {
            struct v4l2_fract t = sp->parm.capture.timeperframe;
            if (dev.streaming) return EBUSY;
            if (t.numerator && t.denominator) {
                double want = (double)t.denominator / t.numerator, best_d = 1e30;
                for (int i = 0; i < cfg.nfps; i++) {
                    double d = want > cfg.fps[i] ? want - cfg.fps[i] : cfg.fps[i] - want;
                    if (d < best_d) { best_d = d; dev.fps = cfg.fps[i]; }
                }
            }
            snprintf(note, nsz, "asked %u/%u", t.denominator, t.numerator);
        }
        memset(&sp->parm, 0, sizeof sp->parm);
        sp->parm.capture.capability = V4L2_CAP_TIMEPERFRAME;
        sp->parm.capture.timeperframe.numerator = 1;
        sp->parm.capture.timeperframe.denominator = dev.fps;
        sp->parm.capture.readbuffers = dev.nbufs;
        return 0;
    }
    case VIDIOC_G_INPUT: *(int *)arg = (int)dev.input; return 0;
    case VIDIOC_S_INPUT: if (*(int *)arg != 0) return EINVAL; dev.input = 0; return 0;
    case VIDIOC_ENUMINPUT: {
        struct v4l2_input *in = arg;
        if (in->index != 0) return EINVAL;
        memset(in, 0, sizeof *in);
        snprintf((char *)in->name, sizeof in->name, "Camera 1");
        in->type = V4L2_INPUT_TYPE_CAMERA;
        return 0;
    }
    case VIDIOC_REQBUFS: {
        struct v4l2_requestbuffers *rb = arg;
        if (rb->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || rb->memory != V4L2_MEMORY_MMAP) return EINVAL;
        if (dev.owner_fd >= 0 && dev.owner_fd != f->fd) return EBUSY;
        if (dev.streaming) return EBUSY;
        if (any_mapped_locked()) return EBUSY;
        snprintf(note, nsz, "asked %u", rb->count);
        free_buffers_locked();
        if (rb->count == 0) return 0;
        uint32_t n = rb->count < cfg.min_buffers ? cfg.min_buffers : rb->count;
        if (n > MAXBUF) n = MAXBUF;
        size_t len = (dev.pix.sizeimage + 4095) & ~(size_t)4095;
        for (uint32_t i = 0; i < n; i++) {
            void *m = REAL(mmap, "mmap")(NULL, len, PROT_READ | PROT_WRITE,
                                          MAP_SHARED | MAP_ANONYMOUS, -1, 0);
            int slot = -1;
            for (int k = 0; k < MAXREGION && slot < 0; k++) if (!regions[k].addr) slot = k;
            if (m == MAP_FAILED || slot < 0) { dev.nbufs = i; free_buffers_locked(); return ENOMEM; }
            regions[slot] = (region){m, len, 0, 1};
            fbuf *b = &dev.bufs[i]; memset(b, 0, sizeof *b);
            b->mem = m; b->len = len; b->state = B_DEQUEUED;
            b->info.index = i; b->info.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
            b->info.memory = V4L2_MEMORY_MMAP; b->info.length = dev.pix.sizeimage;
            b->info.m.offset = i << OFFSET_SHIFT; b->info.field = V4L2_FIELD_NONE;
        }
        dev.nbufs = (int)n; dev.owner_fd = f->fd; rb->count = n;
        rb->capabilities = V4L2_BUF_CAP_SUPPORTS_MMAP;
        return 0;
    }
    case VIDIOC_QUERYBUF: case VIDIOC_QBUF: case VIDIOC_DQBUF: {
        struct v4l2_buffer *vb = arg;
        if (vb->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || vb->memory != V4L2_MEMORY_MMAP) return EINVAL;
        if (dev.owner_fd != f->fd) return EBUSY;
        if (req == VIDIOC_DQBUF) {
            if (!dev.streaming) return EINVAL;
            while (dev.nd == 0) {
                if (f->nonblock) return EAGAIN;
                pthread_cond_wait(&cv, &mu);
                if (f->gen != dev.gen) return ENODEV;
                if (!dev.streaming) return EINVAL;
            }
            int idx = dev.done[0];
            memmove(dev.done, dev.done + 1, sizeof(int) * --dev.nd);
            if (dev.nd == 0) evt_drain(f->fd);
            dev.bufs[idx].state = B_DEQUEUED;
            dev.bufs[idx].info.flags &= ~V4L2_BUF_FLAG_DONE;
            *vb = dev.bufs[idx].info;
            snprintf(note, nsz, "buf=%d seq=%u ts=%ld.%06ld", idx, vb->sequence,
                     (long)vb->timestamp.tv_sec, (long)vb->timestamp.tv_usec);
            return 0;
        }
        if (vb->index >= (uint32_t)dev.nbufs) return EINVAL;
        fbuf *b = &dev.bufs[vb->index];
        snprintf(note, nsz, "buf=%u", vb->index);
        if (req == VIDIOC_QBUF) {
            if (b->state != B_DEQUEUED) return EINVAL;
            b->state = B_QUEUED; b->info.flags = V4L2_BUF_FLAG_QUEUED;
            dev.queued[dev.nq++] = (int)vb->index;
        }
        *vb = b->info;
        region *r = region_of(b->mem);
        if (r && r->mapped) vb->flags |= V4L2_BUF_FLAG_MAPPED;
        return 0;
    }
    case VIDIOC_STREAMON: case VIDIOC_STREAMOFF: {
        if (*(int *)arg != V4L2_BUF_TYPE_VIDEO_CAPTURE) return EINVAL;
        if (dev.owner_fd != f->fd) return EINVAL;
        if (req == VIDIOC_STREAMON) {
            if (dev.streaming) return 0;
            dev.streaming = 1; dev.sequence = 0; dev.stop = 0; dev.thread_alive = 1;
            pthread_t t; pthread_attr_t a; pthread_attr_init(&a);
            pthread_attr_setdetachstate(&a, PTHREAD_CREATE_DETACHED);
            if (pthread_create(&t, &a, producer, (void *)(intptr_t)dev.gen) != 0) {
                dev.streaming = 0; dev.thread_alive = 0; return ENOMEM;
            }
            return 0;
        }
        dev.streaming = 0;
        wait_producer_exit_locked();
        for (int i = 0; i < dev.nbufs; i++) { dev.bufs[i].state = B_DEQUEUED; dev.bufs[i].info.flags = 0; }
        dev.nq = dev.nd = 0; evt_drain(f->fd);
        return 0;
    }
    case VIDIOC_QUERYCTRL: {
        struct v4l2_queryctrl *q = arg;
        int i = -1;
        if (q->id & V4L2_CTRL_FLAG_NEXT_CTRL) {
            uint32_t after = q->id & ~V4L2_CTRL_FLAG_NEXT_CTRL, best = UINT32_MAX;
            for (int k = 0; k < NCTRL; k++)
                if (dev.present_ctrl[k] && CTRLS[k].id > after && CTRLS[k].id < best) { best = CTRLS[k].id; i = k; }
        } else {
            i = ctrl_index(q->id);
        }
        if (i < 0) return EINVAL;
        memset(q, 0, sizeof *q);
        q->id = CTRLS[i].id; q->type = CTRLS[i].type;
        snprintf((char *)q->name, sizeof q->name, "%s", CTRLS[i].name);
        q->minimum = CTRLS[i].min; q->maximum = CTRLS[i].max;
        q->step = CTRLS[i].step; q->default_value = CTRLS[i].def;
        q->flags = ctrl_inactive(i) ? V4L2_CTRL_FLAG_INACTIVE : 0;
        snprintf(note, nsz, "%s", CTRLS[i].name);
        return 0;
    }
    case VIDIOC_QUERYMENU: {
        struct v4l2_querymenu *m = arg;
        int i = ctrl_index(m->id);
        if (i < 0 || CTRLS[i].type != V4L2_CTRL_TYPE_MENU) return EINVAL;
        if ((int32_t)m->index < CTRLS[i].min || (int32_t)m->index > CTRLS[i].max) return EINVAL;
        if (CTRLS[i].skip_mask & (1ull << m->index)) return EINVAL;
        snprintf((char *)m->name, sizeof m->name, "%s", MENU_EXPOSURE[m->index]);
        return 0;
    }
    case VIDIOC_G_CTRL: case VIDIOC_S_CTRL: {
        struct v4l2_control *c = arg;
        int i = ctrl_index(c->id);
        if (i < 0) { snprintf(note, nsz, "id=0x%x (absent)", c->id); return EINVAL; }
        const ctrl_def *d = &CTRLS[i];
        if (req == VIDIOC_G_CTRL) {
            c->value = dev.val[i];
            snprintf(note, nsz, "%s -> %d", d->name, c->value);
            return 0;
        }
        int32_t v = c->value;
        snprintf(note, nsz, "%s=%d", d->name, v);
        if (d->type == V4L2_CTRL_TYPE_MENU) {
            if (v < d->min || v > d->max) return ERANGE;
            if (d->skip_mask & (1ull << v)) return EINVAL;
        } else {
            if (ctrl_inactive(i)) return EACCES;
            if (v < d->min) v = d->min;
            if (v > d->max) v = d->max;
            v = d->min + ((v - d->min + d->step / 2) / d->step) * d->step;
            if (v > d->max) v -= d->step;
        }
        snprintf(note, nsz, "%s=%d (now %d)", d->name, c->value, v);
        dev.val[i] = v; c->value = v;
        return 0;
    }
    default:
        snprintf(note, nsz, "UNHANDLED");
        return ENOTTY;
    }
}

static const char *ioctl_name(unsigned long r) {
    switch (r) {
#define N(x) case x: return #x;
    N(VIDIOC_QUERYCAP) N(VIDIOC_ENUM_FMT) N(VIDIOC_ENUM_FRAMESIZES) N(VIDIOC_ENUM_FRAMEINTERVALS)
    N(VIDIOC_G_FMT) N(VIDIOC_S_FMT) N(VIDIOC_TRY_FMT) N(VIDIOC_G_PARM) N(VIDIOC_S_PARM)
    N(VIDIOC_G_INPUT) N(VIDIOC_S_INPUT) N(VIDIOC_ENUMINPUT) N(VIDIOC_REQBUFS) N(VIDIOC_QUERYBUF)
    N(VIDIOC_QBUF) N(VIDIOC_DQBUF) N(VIDIOC_STREAMON) N(VIDIOC_STREAMOFF) N(VIDIOC_QUERYCTRL)
    N(VIDIOC_QUERYMENU) N(VIDIOC_G_CTRL) N(VIDIOC_S_CTRL)
#undef N
    default: return "?";
    }
}

int ioctl(int fd, unsigned long req, ...) {
    va_list ap; va_start(ap, req); void *arg = va_arg(ap, void *); va_end(ap);
    pthread_mutex_lock(&mu);
    fdrec *f = fd_lookup(fd);
    if (!f) {
        pthread_mutex_unlock(&mu);
        return REAL(ioctl, "ioctl")(fd, req, arg);
    }
    char note[160] = "";
    int err = ioctl_locked(f, req, arg, note, sizeof note);
    pthread_mutex_unlock(&mu);
    if (!(req == VIDIOC_DQBUF && err == EAGAIN))
        logf_("IOCTL fd=%d %s(0x%lx) %s -> %s", fd, ioctl_name(req), req, note,
              err ? strerror(err) : "ok");
    if (err) { errno = err; return -1; }
    return 0;
}

/* ---------------------------------------------------------------- open / close ------------- */
static int fake_open(const char *path, int flags, int *handled) {
    *handled = path && cfg.device[0] && strcmp(path, cfg.device) == 0;
    if (!*handled) return -1;
    pthread_mutex_lock(&mu);
    int rc = -1, err = 0;
    if (check_unplug_locked() || path_exists(cfg.drop_file)) {
        err = ENOENT;
    } else {
        if (!dev.present) device_reset_locked();
        int slot = -1;
        for (int i = 0; i < MAXFD && slot < 0; i++) if (fds[i].fd < 0) slot = i;
        if (slot < 0) err = EMFILE;
        else {
            rc = eventfd(0, EFD_NONBLOCK | ((flags & O_CLOEXEC) ? EFD_CLOEXEC : 0));
            if (rc < 0) err = errno;
            else fds[slot] = (fdrec){rc, dev.gen, (flags & O_NONBLOCK) != 0};
        }
    }
    pthread_mutex_unlock(&mu);
    if (err) logf_("OPEN %s flags=0x%x -> %s", path, flags, strerror(err));
    else logf_("OPEN %s flags=0x%x -> fd=%d", path, flags, rc);
    if (err) errno = err;
    return rc;
}

#define OPEN_WRAPPER(name, sym)                                                    \
    int name(const char *path, int flags, ...) {                                   \
        int handled, rc = fake_open(path, flags, &handled);                        \
        if (handled) return rc;                                                    \
        mode_t mode = 0;                                                           \
        if (flags & (O_CREAT | __O_TMPFILE)) {                                     \
            va_list ap; va_start(ap, flags); mode = va_arg(ap, mode_t); va_end(ap); \
        }                                                                          \
        return REAL(name, sym)(path, flags, mode);                                 \
    }
OPEN_WRAPPER(open, "open")
OPEN_WRAPPER(open64, "open64")

int openat(int dirfd, const char *path, int flags, ...) {
    int handled, rc = fake_open(path, flags, &handled);
    if (handled) return rc;
    mode_t mode = 0;
    if (flags & (O_CREAT | __O_TMPFILE)) { va_list ap; va_start(ap, flags); mode = va_arg(ap, mode_t); va_end(ap); }
    return REAL(openat, "openat")(dirfd, path, flags, mode);
}
int openat64(int dirfd, const char *path, int flags, ...) {
    int handled, rc = fake_open(path, flags, &handled);
    if (handled) return rc;
    mode_t mode = 0;
    if (flags & (O_CREAT | __O_TMPFILE)) { va_list ap; va_start(ap, flags); mode = va_arg(ap, mode_t); va_end(ap); }
    return REAL(openat64, "openat64")(dirfd, path, flags, mode);
}
int __open_2(const char *path, int flags) {
    int handled, rc = fake_open(path, flags, &handled);
    return handled ? rc : REAL(open_2, "__open_2")(path, flags);
}
int __open64_2(const char *path, int flags) {
    int handled, rc = fake_open(path, flags, &handled);
    return handled ? rc : REAL(open64_2, "__open64_2")(path, flags);
}

int close(int fd) {
    pthread_mutex_lock(&mu);
    fdrec *f = fd_lookup(fd);
    if (f) {
        if (f->gen == dev.gen && dev.owner_fd == fd) {
            dev.streaming = 0;
            wait_producer_exit_locked();
            free_buffers_locked();
        }
        f->fd = -1;
        logf_("CLOSE fd=%d", fd);
    }
    pthread_mutex_unlock(&mu);
    return REAL(close, "close")(fd);
}

/* ---------------------------------------------------------------- mmap --------------------- */
static void *fake_mmap(void *addr, size_t len, int prot, int flags, int fd, off_t off, int *handled) {
    (void)addr; (void)prot; (void)flags;
    pthread_mutex_lock(&mu);
    fdrec *f = fd_lookup(fd);
    *handled = f != NULL;
    void *res = MAP_FAILED; int err = 0;
    if (f) {
        uint32_t idx = (uint32_t)(off >> OFFSET_SHIFT);
        if (f->gen != dev.gen) err = ENODEV;
        else if (dev.owner_fd != fd || idx >= (uint32_t)dev.nbufs || len > dev.bufs[idx].len) err = EINVAL;
        else {
            region *r = region_of(dev.bufs[idx].mem);
            r->mapped++;
            res = r->addr;
        }
        logf_("MMAP fd=%d off=0x%lx len=%zu -> %s", fd, (long)off, len, err ? strerror(err) : "ok");
    }
    pthread_mutex_unlock(&mu);
    if (err) errno = err;
    return res;
}
void *mmap(void *addr, size_t len, int prot, int flags, int fd, off_t off) {
    int handled; void *r = fake_mmap(addr, len, prot, flags, fd, off, &handled);
    return handled ? r : REAL(mmap, "mmap")(addr, len, prot, flags, fd, off);
}
void *mmap64(void *addr, size_t len, int prot, int flags, int fd, off_t off) {
    int handled; void *r = fake_mmap(addr, len, prot, flags, fd, off, &handled);
    return handled ? r : REAL(mmap64, "mmap64")(addr, len, prot, flags, fd, off);
}

int munmap(void *addr, size_t len) {
    pthread_mutex_lock(&mu);
    region *r = region_of(addr);
    if (r && r->mapped > 0) {
        r->mapped--;
        if (!r->live && !r->mapped) {
            while (dev.thread_alive) pthread_cond_wait(&cv, &mu); /* an orphan may be being filled */
            REAL(munmap, "munmap")(r->addr, r->len);
            r->addr = NULL;
        }
        pthread_mutex_unlock(&mu);
        logf_("MUNMAP len=%zu", len);
        return 0;
    }
    pthread_mutex_unlock(&mu);
    return REAL(munmap, "munmap")(addr, len);
}

/* ---------------------------------------------------------------- select / poll ------------ */
/* 1 = dead (unplugged), 2 = alive but not streaming on this fd, 0 = alive and streaming. */
static int fd_condition_locked(fdrec *f) {
    if (f->gen != dev.gen || !dev.present || check_unplug_locked()) return 1;
    if (!dev.streaming || dev.owner_fd != f->fd) return 2;
    return 0;
}

int poll(struct pollfd *pfd, nfds_t n, int timeout) {
    int forced = 0;
    pthread_mutex_lock(&mu);
    for (nfds_t i = 0; i < n; i++) {
        fdrec *f = fd_lookup(pfd[i].fd);
        if (f && fd_condition_locked(f)) forced = 1;
    }
    pthread_mutex_unlock(&mu);
    int r = REAL(poll, "poll")(pfd, n, forced ? 0 : timeout);
    if (r < 0) return r;
    int count = 0;
    pthread_mutex_lock(&mu);
    for (nfds_t i = 0; i < n; i++) {
        fdrec *f = fd_lookup(pfd[i].fd);
        if (f) {
            int c = fd_condition_locked(f);
            short ev = pfd[i].revents & (POLLIN | POLLRDNORM);
            if (ev) ev |= (pfd[i].events & (POLLIN | POLLRDNORM));
            if (c == 1) ev = POLLERR | POLLHUP;
            else if (c == 2) ev = POLLERR;
            pfd[i].revents = ev;
        }
        if (pfd[i].revents) count++;
    }
    pthread_mutex_unlock(&mu);
    if (forced || count != r) logf_("POLL -> %d", count);
    return count;
}

int select(int nfds, fd_set *rd, fd_set *wr, fd_set *ex, struct timeval *tv) {
    int forced = 0;
    pthread_mutex_lock(&mu);
    for (int fd = 0; fd < nfds; fd++) {
        fdrec *f = fd_lookup(fd);
        if (f && ((rd && FD_ISSET(fd, rd)) || (ex && FD_ISSET(fd, ex))) && fd_condition_locked(f))
            forced = 1;
    }
    pthread_mutex_unlock(&mu);
    fd_set r0, w0, e0; /* kernel select reports an error condition as readable + writable */
    if (rd) r0 = *rd;
    if (wr) w0 = *wr;
    if (ex) e0 = *ex;
    struct timeval zero = {0, 0};
    int r = REAL(select, "select")(nfds, rd, wr, ex, forced ? &zero : tv);
    if (r < 0) return r;
    int count = 0;
    pthread_mutex_lock(&mu);
    for (int fd = 0; fd < nfds; fd++) {
        fdrec *f = fd_lookup(fd);
        if (f) {
            int c = fd_condition_locked(f);
            if (c && rd && FD_ISSET(fd, &r0)) FD_SET(fd, rd);
            if (wr && FD_ISSET(fd, wr) && !(c && FD_ISSET(fd, &w0))) FD_CLR(fd, wr);
            if (ex && FD_ISSET(fd, ex) && !(c && FD_ISSET(fd, &e0))) FD_CLR(fd, ex);
        }
        count += (rd && FD_ISSET(fd, rd)) + (wr && FD_ISSET(fd, wr)) + (ex && FD_ISSET(fd, ex));
    }
    pthread_mutex_unlock(&mu);
    if (forced) logf_("SELECT -> %d (device error)", count);
    return count;
}

/* ---------------------------------------------------------------- init --------------------- */
static void copy_env(char *dst, size_t n, const char *name) {
    const char *v = getenv(name);
    snprintf(dst, n, "%s", v ? v : "");
}

__attribute__((constructor)) static void fake_init(void) {
    for (int i = 0; i < MAXFD; i++) fds[i].fd = -1;
    copy_env(cfg.device, sizeof cfg.device, "FAKE_V4L2_DEVICE");
    copy_env(cfg.scene_file, sizeof cfg.scene_file, "FAKE_V4L2_SCENE_FILE");
    copy_env(cfg.drop_file, sizeof cfg.drop_file, "FAKE_V4L2_DROP_FILE");
    copy_env(cfg.stall_file, sizeof cfg.stall_file, "FAKE_V4L2_STALL_FILE");
    copy_env(cfg.missing, sizeof cfg.missing, "FAKE_V4L2_MISSING_CTRLS");
    char buf[512], *save, *tok;
    copy_env(buf, sizeof buf, "FAKE_V4L2_FORMATS");
    for (tok = strtok_r(buf[0] ? buf : strcpy(buf, "YUYV,GREY"), ",", &save); tok && cfg.nfmt < MAXFMT;
         tok = strtok_r(NULL, ",", &save))
        cfg.fmts[cfg.nfmt++] = fourcc_of(tok);
    copy_env(buf, sizeof buf, "FAKE_V4L2_SIZES");
    for (tok = strtok_r(buf[0] ? buf : strcpy(buf, "640x480,320x240,1280x720"), ",", &save);
         tok && cfg.nsize < MAXSIZE; tok = strtok_r(NULL, ",", &save)) {
        unsigned w, h;
        if (sscanf(tok, "%ux%u", &w, &h) == 2) cfg.sizes[cfg.nsize++] = (size2){w, h};
    }
    copy_env(buf, sizeof buf, "FAKE_V4L2_FPS");
    for (tok = strtok_r(buf[0] ? buf : strcpy(buf, "30,15,5"), ",", &save); tok && cfg.nfps < MAXFPS;
         tok = strtok_r(NULL, ",", &save))
        if (atoi(tok) > 0) cfg.fps[cfg.nfps++] = (uint32_t)atoi(tok);
    copy_env(buf, sizeof buf, "FAKE_V4L2_MIN_BUFFERS");
    cfg.min_buffers = buf[0] ? (uint32_t)atoi(buf) : 2;
    copy_env(buf, sizeof buf, "FAKE_V4L2_CLOCK");
    cfg.clock_mode = strcmp(buf, "realtime") == 0 ? 1 : strcmp(buf, "zero") == 0 ? 2 : 0;
    copy_env(buf, sizeof buf, "FAKE_V4L2_LOG");
    if (buf[0]) cfg.log_fd = REAL(open, "open")(buf, O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (!cfg.nfmt) cfg.fmts[cfg.nfmt++] = V4L2_PIX_FMT_YUYV;
    if (!cfg.nsize) cfg.sizes[cfg.nsize++] = (size2){640, 480};
    if (!cfg.nfps) cfg.fps[cfg.nfps++] = 30;
    pthread_mutex_lock(&mu);
    device_reset_locked();
    pthread_mutex_unlock(&mu);
}
