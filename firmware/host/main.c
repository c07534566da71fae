/*
 * vgc-board: the board core (firmware/src) on Linux, with a simulated hardware layer
 * (sim_plant.h: six DC motors on ball screws, quadrature encoders, no tracker), served
 * on a pseudo-terminal. It prints the pty's path (the serial port a host opens) as the
 * first line of stdout once it can answer, and serves until SIGTERM or SIGINT. SIGUSR1
 * prints the link counters on stderr; so does exiting.
 *
 * Run `vgc-board --help` for the options.
 */
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "sim_plant.h"
#include "vgc_board.h"

typedef struct {
    int fd; /* the pty's master side */
    struct timespec t0;
    sim_plant_t plant;
    bool verbose;
    vgc_receiver_t log_rx; /* decodes what arrives, for --verbose */
    unsigned long bytes_dropped;
} sim_t;

static volatile sig_atomic_t stop_requested = 0;
static volatile sig_atomic_t stats_requested = 0;

static void on_stop(int sig) {
    (void)sig;
    stop_requested = 1;
}

static void on_stats(int sig) {
    (void)sig;
    stats_requested = 1;
}

/* -- the simulated hardware layer ------------------------------------------------------ */

static double seconds(const sim_t *s) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)(t.tv_sec - s->t0.tv_sec) + (double)(t.tv_nsec - s->t0.tv_nsec) * 1e-9;
}

static uint32_t hal_micros(void *ctx) {
    const double us = seconds(ctx) * 1e6;
    return (uint32_t)(unsigned long long)us; /* wraps at 2^32 like a board's counter */
}

static const char *type_name(uint8_t type) {
    switch (type) {
    case VGC_TYPE_HELLO: return "Hello";
    case VGC_TYPE_SET_VOLTAGES: return "SetVoltages";
    case VGC_TYPE_SET_ROD_SETPOINTS: return "SetRodSetpoints";
    case VGC_TYPE_HEARTBEAT: return "Heartbeat";
    case VGC_TYPE_CLEAR_FAULT: return "ClearFault";
    case VGC_TYPE_HOME: return "Home";
    case VGC_TYPE_HELLO_ACK: return "HelloAck";
    case VGC_TYPE_TELEMETRY: return "Telemetry";
    case VGC_TYPE_FAULT: return "Fault";
    case VGC_TYPE_ACK: return "Ack";
    default: return "?";
    }
}

static void log_message(const sim_t *s, const char *dir, const vgc_message_t *m) {
    fprintf(stderr, "vgc-board: %.6f %s %s seq %u", seconds(s), dir, type_name(m->type),
            (unsigned)m->seq);
    if (m->type == VGC_TYPE_FAULT) {
        fprintf(stderr, " code %u \"%.*s\"", (unsigned)m->u.fault.code,
                (int)m->u.fault.text_len, m->u.fault.text);
    } else if (m->type == VGC_TYPE_TELEMETRY) {
        fprintf(stderr, " status 0x%02x", (unsigned)m->u.telemetry.status);
    }
    fputc('\n', stderr);
}

static size_t hal_serial_read(void *ctx, uint8_t *buf, size_t cap) {
    sim_t *s = ctx;
    const ssize_t n = read(s->fd, buf, cap);
    if (n <= 0) {
        return 0; /* EAGAIN: nothing yet */
    }
    if (s->verbose) {
        for (ssize_t i = 0; i < n; i++) {
            vgc_message_t m;
            const int rc = vgc_receiver_push(&s->log_rx, buf[i], &m);
            if (rc == VGC_OK) {
                log_message(s, "<-", &m);
            } else if (rc < 0) {
                fprintf(stderr, "vgc-board: %.6f <- invalid frame (error %d)\n", seconds(s), rc);
            }
        }
    }
    return (size_t)n;
}

static void hal_serial_write(void *ctx, const uint8_t *data, size_t n) {
    sim_t *s = ctx;
    if (s->verbose) {
        vgc_message_t m;
        if (vgc_decode_frame(data, n, &m) == VGC_OK) {
            log_message(s, "->", &m);
        }
    }
    for (int tries = 0; n > 0 && tries < 20;) {
        const ssize_t k = write(s->fd, data, n);
        if (k > 0) {
            data += k;
            n -= (size_t)k;
        } else if (k < 0 && errno != EAGAIN && errno != EINTR) {
            break;
        } else {
            struct pollfd p = {.fd = s->fd, .events = POLLOUT, .revents = 0};
            poll(&p, 1, 1); /* nobody reading the pty: wait up to 20 ms, then drop */
            tries++;
        }
    }
    s->bytes_dropped += n;
}

static void hal_pwm_write(void *ctx, unsigned motor, int16_t duty) {
    sim_t *s = ctx;
    sim_plant_advance(&s->plant, seconds(s));
    s->plant.duty[motor] = (double)duty / VGC_DUTY_MAX;
}

static void hal_drivers_enable(void *ctx, bool on) {
    sim_t *s = ctx;
    sim_plant_advance(&s->plant, seconds(s));
    s->plant.enabled = on;
}

static int32_t hal_encoder_read(void *ctx, unsigned motor) {
    sim_t *s = ctx;
    sim_plant_advance(&s->plant, seconds(s));
    return sim_plant_encoder(&s->plant, motor);
}

/* -- options ------------------------------------------------------------------------ */

static const char usage[] =
    "usage: vgc-board [options]\n"
    "\n"
    "The vgc-lab board firmware's core on a simulated board: opens a pseudo-terminal,\n"
    "prints its path (the serial port to give the host, e.g. vgc run --backend serial\n"
    "--serial-port /dev/pts/N) as the first line of stdout, and serves the protocol of\n"
    "docs/serial-protocol.md until SIGTERM or SIGINT. SIGUSR1 prints the link counters\n"
    "on stderr (as exiting does).\n"
    "\n"
    "The plant: each rod a DC motor on a ball screw, its speed following the voltage\n"
    "through a first-order lag (tau dv/dt = gain u - v), quadrature encoders counting\n"
    "rod displacement * counts_per_m. No tracker (CAP_TRACKER is not announced).\n"
    "\n"
    "options:\n"
    "  --watchdog-ms MS      watchdog timeout from power-up until a Hello sets one (50)\n"
    "  --voltage-limit V     the board's clamp, announced in HelloAck (24)\n"
    "  --supply V            the H-bridges' supply: 100 %% PWM duty (24)\n"
    "  --counts-per-m N      encoder counts per metre of rod (1000000: 1 um)\n"
    "  --rod-zero L,L,L,L,L,L  rod lengths at counts 0, m (vgc-lab's straight arm:\n"
    "                        0.435,0.435,0.435,0.87,0.87,0.87)\n"
    "  --speed-per-volt MM_S rod no-load speed per volt, mm/s per V (5)\n"
    "  --tau-ms MS           the rods' mechanical time constant (20)\n"
    "  --travel-mm MM        travel from home beyond which OVER_TRAVEL latches (70; 0 none)\n"
    "  --bad-frames N        invalid frames within 1 s that latch BAD_FRAMES (10; 0 never)\n"
    "  --setpoint-kp V_PER_M gain of the board's rod loop for SetRodSetpoints (2000;\n"
    "                        0: no CAP_SETPOINT, SetRodSetpoints latches Fault(OTHER))\n"
    "  --no-homing           homed from power-up, no CAP_HOMING (absolute encoders)\n"
    "  --seed N              N > 0: motors spread +-5 %% in gain and tau, rods started\n"
    "                        within +-1 mm, counters at random values (0: identical, at 0)\n"
    "  --firmware NAME       HelloAck.firmware, ASCII, at most 16 bytes (vgc-board-sim 1)\n"
    "  --verbose             every frame in and out, on stderr\n"
    "  --help                this text\n";

typedef struct {
    vgc_board_config_t cfg;
    double speed_mm_s_per_v;
    double tau_ms;
    double travel_mm;
    unsigned long seed;
    bool verbose;
} options_t;

static int fail(const char *option, const char *value, const char *expected) {
    fprintf(stderr, "vgc-board: %s %s is not allowed: %s (see --help)\n", option, value,
            expected);
    return 2;
}

static bool parse_double(const char *text, double low, double high, double *out) {
    char *end = NULL;
    errno = 0;
    const double x = strtod(text, &end);
    if (errno != 0 || end == text || *end != '\0' || !(x >= low && x <= high)) {
        return false;
    }
    *out = x;
    return true;
}

static bool parse_rod_zero(const char *text, float out[VGC_MOTORS]) {
    const char *p = text;
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        char *end = NULL;
        errno = 0;
        const double x = strtod(p, &end);
        if (errno != 0 || end == p || !(x > 0.0 && x < 100.0)) {
            return false;
        }
        out[j] = (float)x;
        if (j + 1 < VGC_MOTORS && *end != ',') {
            return false;
        }
        p = end + (j + 1 < VGC_MOTORS ? 1 : 0);
    }
    return *p == '\0';
}

/* One option with its value: 0 when taken, else the exit status. */
static int take_option(options_t *o, const char *name, const char *value) {
    double x = 0.0;
    vgc_board_config_t *c = &o->cfg;
    if (strcmp(name, "--watchdog-ms") == 0) {
        if (!parse_double(value, 1, 65535, &x) || x != (double)(long)x)
            return fail(name, value, "an integer number of ms, 1 .. 65535");
        c->watchdog_ms = (uint16_t)x;
    } else if (strcmp(name, "--voltage-limit") == 0) {
        if (!parse_double(value, 1e-3, 1000, &x))
            return fail(name, value, "a voltage above 0 and at most 1000 V");
        c->voltage_limit_v = (float)x;
    } else if (strcmp(name, "--supply") == 0) {
        if (!parse_double(value, 1e-3, 1000, &x))
            return fail(name, value, "a voltage above 0 and at most 1000 V");
        c->supply_v = (float)x;
    } else if (strcmp(name, "--counts-per-m") == 0) {
        if (!parse_double(value, 1, 4294967295.0, &x) || x != (double)(unsigned long)x)
            return fail(name, value, "an integer 1 .. 4294967295");
        c->counts_per_m = (uint32_t)x;
    } else if (strcmp(name, "--rod-zero") == 0) {
        if (!parse_rod_zero(value, c->rod_zero_m))
            return fail(name, value, "six lengths in m, comma-separated, each above 0");
    } else if (strcmp(name, "--speed-per-volt") == 0) {
        if (!parse_double(value, 1e-6, 1e4, &o->speed_mm_s_per_v))
            return fail(name, value, "a speed per volt above 0, mm/s per V");
    } else if (strcmp(name, "--tau-ms") == 0) {
        if (!parse_double(value, 0, 1e5, &o->tau_ms))
            return fail(name, value, "a time constant of 0 ms or more");
    } else if (strcmp(name, "--travel-mm") == 0) {
        if (!parse_double(value, 0, 1e5, &o->travel_mm))
            return fail(name, value, "a travel of 0 mm (no limit) or more");
    } else if (strcmp(name, "--bad-frames") == 0) {
        if (!parse_double(value, 0, 65535, &x) || x != (double)(long)x)
            return fail(name, value, "an integer 0 .. 65535");
        c->bad_frames = (uint16_t)x;
    } else if (strcmp(name, "--setpoint-kp") == 0) {
        if (!parse_double(value, 0, 1e7, &x))
            return fail(name, value, "a gain of 0 V/m or more");
        c->setpoint_kp_v_per_m = (float)x;
    } else if (strcmp(name, "--seed") == 0) {
        if (!parse_double(value, 0, 4294967295.0, &x) || x != (double)(unsigned long)x)
            return fail(name, value, "an integer 0 .. 4294967295");
        o->seed = (unsigned long)x;
    } else if (strcmp(name, "--firmware") == 0) {
        const size_t n = strlen(value);
        bool ascii = n > 0 && n <= VGC_FIRMWARE_SIZE;
        for (size_t i = 0; ascii && i < n; i++) {
            ascii = (unsigned char)value[i] >= 0x20 && (unsigned char)value[i] < 0x7F;
        }
        if (!ascii)
            return fail(name, value, "printable ASCII, 1 .. 16 bytes");
        memset(c->firmware, 0, sizeof c->firmware);
        memcpy(c->firmware, value, n);
    } else {
        fprintf(stderr, "vgc-board: unknown option %s (see --help)\n", name);
        return 2;
    }
    return 0;
}

static void default_options(options_t *o) {
    memset(o, 0, sizeof *o);
    vgc_board_default_config(&o->cfg);
    static const char name[] = "vgc-board-sim 1";
    memset(o->cfg.firmware, 0, sizeof o->cfg.firmware);
    memcpy(o->cfg.firmware, name, sizeof name);
    static const float zero[VGC_MOTORS] = {0.435f, 0.435f, 0.435f, 0.87f, 0.87f, 0.87f};
    memcpy(o->cfg.rod_zero_m, zero, sizeof zero);
    o->cfg.setpoint_kp_v_per_m = 2000.0f;
    o->cfg.setpoint_kd_v_s_per_m = 0.0f;
    o->speed_mm_s_per_v = 5.0;
    o->tau_ms = 20.0;
    o->travel_mm = 70.0;
}

/* 0 to run, 1 after --help, else the exit status. */
static int parse_options(options_t *o, int argc, char **argv) {
    default_options(o);
    for (int i = 1; i < argc; i++) {
        const char *arg = argv[i];
        if (strcmp(arg, "--help") == 0 || strcmp(arg, "-h") == 0) {
            fputs(usage, stdout);
            return 1;
        }
        if (strcmp(arg, "--verbose") == 0) {
            o->verbose = true;
            continue;
        }
        if (strcmp(arg, "--no-homing") == 0) {
            o->cfg.homing = false;
            continue;
        }
        char name[64];
        const char *eq = strchr(arg, '=');
        const char *value = NULL;
        if (eq != NULL && (size_t)(eq - arg) < sizeof name) {
            memcpy(name, arg, (size_t)(eq - arg));
            name[eq - arg] = '\0';
            value = eq + 1;
        } else if (strlen(arg) < sizeof name && i + 1 < argc && strncmp(arg, "--", 2) == 0) {
            strcpy(name, arg);
            value = argv[++i];
        } else {
            fprintf(stderr, "vgc-board: %s needs a value, or is unknown (see --help)\n", arg);
            return 2;
        }
        const int rc = take_option(o, name, value);
        if (rc != 0) {
            return rc;
        }
    }
    const double travel = o->travel_mm * 1e-3 * o->cfg.counts_per_m + 0.5;
    if (travel >= 2147483647.0) {
        return fail("--travel-mm", "(with --counts-per-m)", "a travel of fewer than 2^31 counts");
    }
    o->cfg.travel_counts = (int32_t)travel;
    return 0;
}

/* -- the pseudo-terminal ---------------------------------------------------------------- */

static int set_raw(int fd) {
    struct termios t;
    if (tcgetattr(fd, &t) != 0) {
        return -1;
    }
    t.c_iflag &= ~(tcflag_t)(IGNBRK | BRKINT | PARMRK | ISTRIP | INLCR | IGNCR | ICRNL | IXON |
                             IXOFF | IXANY);
    t.c_oflag &= ~(tcflag_t)OPOST;
    t.c_lflag &= ~(tcflag_t)(ECHO | ECHONL | ICANON | ISIG | IEXTEN);
    t.c_cflag &= ~(tcflag_t)(CSIZE | PARENB);
    t.c_cflag |= CS8 | CREAD | CLOCAL;
    t.c_cc[VMIN] = 1;
    t.c_cc[VTIME] = 0;
    return tcsetattr(fd, TCSANOW, &t);
}

/* The master side (non-blocking) in *master and the slave, kept open so the pty lives
 * while hosts open and close it; its path in path. 0 or -1 (errno set). */
static int open_pty(int *master, int *slave, char *path, size_t size) {
    const int m = posix_openpt(O_RDWR | O_NOCTTY);
    if (m < 0) {
        return -1;
    }
    const char *name = NULL;
    if (grantpt(m) != 0 || unlockpt(m) != 0 || (name = ptsname(m)) == NULL ||
        strlen(name) >= size) {
        close(m);
        return -1;
    }
    strcpy(path, name);
    const int s = open(path, O_RDWR | O_NOCTTY);
    if (s < 0 || set_raw(s) != 0 || fcntl(m, F_SETFL, fcntl(m, F_GETFL) | O_NONBLOCK) != 0) {
        const int saved = errno;
        if (s >= 0) {
            close(s);
        }
        close(m);
        errno = saved;
        return -1;
    }
    *master = m;
    *slave = s;
    return 0;
}

static void print_stats(const vgc_board_t *b, const sim_t *s) {
    fprintf(stderr,
            "vgc-board: frames_ok=%lu crc_errors=%lu framing_errors=%lu bytes_discarded=%lu "
            "bytes_received=%lu frames_sent=%lu commands=%lu faults=%lu bytes_dropped=%lu\n",
            (unsigned long)b->rx.frames_ok, (unsigned long)b->rx.crc_errors,
            (unsigned long)b->rx.framing_errors, (unsigned long)b->rx.bytes_discarded,
            (unsigned long)b->rx.bytes_received, (unsigned long)b->counters.frames_sent,
            (unsigned long)b->counters.commands, (unsigned long)b->counters.faults,
            s->bytes_dropped);
    fflush(stderr);
}

static void install_signals(void) {
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sigemptyset(&sa.sa_mask);
    sa.sa_handler = on_stop; /* no SA_RESTART: poll() returns at once */
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    sa.sa_handler = on_stats;
    sigaction(SIGUSR1, &sa, NULL);
    sa.sa_handler = SIG_IGN;
    sigaction(SIGPIPE, &sa, NULL);
}

static sim_t sim;
static vgc_board_t board;

int main(int argc, char **argv) {
    options_t o;
    const int rc = parse_options(&o, argc, argv);
    if (rc != 0) {
        return rc == 1 ? 0 : rc;
    }
    install_signals();
    clock_gettime(CLOCK_MONOTONIC, &sim.t0);
    sim.verbose = o.verbose;
    vgc_receiver_init(&sim.log_rx);
    const bool spread = o.seed != 0;
    sim_plant_init(&sim.plant, o.cfg.supply_v, o.speed_mm_s_per_v * 1e-3, o.tau_ms * 1e-3,
                   o.cfg.counts_per_m, spread ? 0.05 : 0.0, spread ? 1e-3 : 0.0,
                   (uint32_t)o.seed, 0.0);
    int slave = -1;
    char path[128];
    if (open_pty(&sim.fd, &slave, path, sizeof path) != 0) {
        fprintf(stderr, "vgc-board: cannot open a pseudo-terminal: %s\n", strerror(errno));
        return 1;
    }
    static const vgc_hal_t hal = {
        .ctx = &sim,
        .micros = hal_micros,
        .serial_read = hal_serial_read,
        .serial_write = hal_serial_write,
        .pwm_write = hal_pwm_write,
        .drivers_enable = hal_drivers_enable,
        .encoder_read = hal_encoder_read,
        .tracker_read = NULL, /* no tracker on this board */
        .drive_fault = NULL,
    };
    if (vgc_board_init(&board, &hal, &o.cfg) != VGC_OK) {
        fprintf(stderr, "vgc-board: the board's configuration is not usable\n");
        return 2;
    }
    printf("%s\n", path);
    fflush(stdout);
    while (!stop_requested) {
        struct pollfd p = {.fd = sim.fd, .events = POLLIN, .revents = 0};
        if (poll(&p, 1, 1) > 0 && (p.revents & (POLLHUP | POLLERR)) && !(p.revents & POLLIN)) {
            struct timespec pause = {0, 1000000}; /* no reader: do not spin */
            nanosleep(&pause, NULL);
        }
        vgc_board_poll(&board);
        if (stats_requested) {
            stats_requested = 0;
            print_stats(&board, &sim);
        }
    }
    vgc_board_outputs_off(&board);
    print_stats(&board, &sim);
    close(slave);
    close(sim.fd);
    return 0;
}
