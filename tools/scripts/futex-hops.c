// futex-hops: the floor under Kestrel's realtime chain, with nothing of Kestrel in it.
//
// Bare futex hand-overs between processes at SCHED_FIFO, 500 times a second, in one
// of two shapes, each member on a CPU of your choice:
//   pingpong  the leader wakes one echo and waits for its answer (two hops: what
//             `kestrel bench`'s raw ping-pong measures, without iceoryx2);
//   chain     the leader (the plant, FIFO 80) wakes two (the rig and the position
//             loop, 76), each wakes the last (the attitude loop, 74, which waits for
//             both), and the last wakes the leader: the realtime chain's shape.
// It prints the leader's publish → answer time, p50 and p99, µs. Every wait has a
// 5 ms timeout and every member dies with the leader: nothing is left spinning.
//
//   cc -O2 -o "$dir/futex-hops" tools/scripts/futex-hops.c    (dir=$(mktemp -d))
//   sudo "$dir/futex-hops" chain 1 1 1 1        the four members' CPUs
//   sudo "$dir/futex-hops" pingpong 1 0         the echo on another CPU
//   sudo "$dir/futex-hops" --hold-idle chain 1 1 1 1
// --hold-idle holds /dev/cpu_dma_latency at 0 while it runs, as `kestrel up` does
// for a realtime flight (sched.cpu_dma_latency_us).
#define _GNU_SOURCE
#include <fcntl.h>
#include <linux/futex.h>
#include <sched.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

typedef struct {
    _Atomic uint32_t gen;
    _Atomic uint32_t waiters;
    char pad[56];
} inbox_t;

static inbox_t *box;
static _Atomic int *stop;
static uint32_t seen[4];

static uint64_t now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint64_t)t.tv_sec * 1000000000ull + (uint64_t)t.tv_nsec;
}

static void notify(int i) {
    atomic_fetch_add(&box[i].gen, 1);
    if (atomic_load(&box[i].waiters))
        syscall(SYS_futex, &box[i].gen, FUTEX_WAKE, 1 << 30, NULL, NULL, 0);
}

// Waits for n notifies on inbox i, or until a 5 ms timeout (as a watchdog would);
// whether they came. A timeout passes nothing on: a member answers only its input.
static int wait_for(int i, uint32_t n) {
    uint64_t until = now_ns() + 5000000;
    for (;;) {
        uint32_t g = atomic_load(&box[i].gen);
        int reached = g - seen[i] >= n;
        if (reached || atomic_load(stop) || now_ns() >= until) {
            seen[i] = g;
            return reached;
        }
        atomic_fetch_add(&box[i].waiters, 1);
        g = atomic_load(&box[i].gen);
        if (g - seen[i] < n) {
            struct timespec ts = {0, 5000000};
            syscall(SYS_futex, &box[i].gen, FUTEX_WAIT, g, &ts, NULL, 0);
        }
        atomic_fetch_sub(&box[i].waiters, 1);
    }
}

static void schedule(int cpu, int prio) {
    cpu_set_t s;
    CPU_ZERO(&s);
    CPU_SET(cpu, &s);
    struct sched_param p = {.sched_priority = prio};
    if (sched_setaffinity(0, sizeof s, &s) || sched_setscheduler(0, SCHED_FIFO, &p))
        perror("futex-hops: scheduling (run as root)");
    mlockall(MCL_CURRENT | MCL_FUTURE);
}

static int cmp(const void *a, const void *b) {
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return x < y ? -1 : x > y;
}

int main(int argc, char **argv) {
    int a = 1, hold = -1;
    if (a < argc && !strcmp(argv[a], "--hold-idle")) {
        hold = open("/dev/cpu_dma_latency", O_WRONLY | O_CLOEXEC);
        int32_t zero = 0;
        if (hold < 0 || write(hold, &zero, sizeof zero) != sizeof zero) {
            perror("futex-hops: /dev/cpu_dma_latency");
            return 1;
        }
        a++;
    }
    int chain = a < argc && !strcmp(argv[a], "chain");
    int members = chain ? 4 : 2;
    if (a >= argc || (!chain && strcmp(argv[a], "pingpong")) || argc - a - 1 != members) {
        fprintf(stderr, "usage: futex-hops [--hold-idle] pingpong CPU CPU | chain CPU CPU CPU CPU\n");
        return 2;
    }
    int cpu[4], prio[4] = {80, 76, 76, 74};
    for (int m = 0; m < members; m++) cpu[m] = atoi(argv[a + 1 + m]);
    if (!chain) prio[1] = 74;
    box = mmap(NULL, 4096, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
    if (box == MAP_FAILED) return 1;
    stop = (_Atomic int *)((char *)box + 2048);
    pid_t leader = getpid();
    for (int m = 1; m < members; m++) {
        if (fork() == 0) {
            prctl(PR_SET_PDEATHSIG, SIGKILL);
            if (getppid() != leader) _exit(0);
            schedule(cpu[m], prio[m]);
            while (!atomic_load(stop)) {
                if (!chain) { if (wait_for(1, 1)) notify(0); }
                else if (m == 3) { if (wait_for(3, 2)) notify(0); }
                else if (wait_for(m, 1)) notify(3);
            }
            _exit(0);
        }
    }
    schedule(cpu[0], prio[0]);
    usleep(100000);
    enum { N = 5000 };
    static uint64_t d[N];
    uint64_t t0 = now_ns() + 1000000;
    for (int k = 0; k < N; k++) {
        uint64_t t = t0 + (uint64_t)k * 2000000ull;
        struct timespec ts = {(time_t)(t / 1000000000ull), (long)(t % 1000000000ull)};
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL)) {}
        seen[0] = atomic_load(&box[0].gen); // a late answer to an earlier tick is not this one's
        uint64_t sent = now_ns();
        if (chain) { notify(1); notify(2); } else notify(1);
        wait_for(0, 1);
        d[k] = now_ns() - sent;
    }
    atomic_store(stop, 1);
    for (int i = 1; i < 4; i++) { notify(i); notify(i); }
    while (wait(NULL) > 0) {}
    qsort(d, N, sizeof d[0], cmp);
    printf("%s%s, CPUs", chain ? "chain" : "pingpong", hold >= 0 ? " --hold-idle" : "");
    for (int m = 0; m < members; m++) printf(" %d", cpu[m]);
    printf(": p50 %.1f µs, p99 %.1f µs\n", d[N / 2] / 1e3, d[N * 99 / 100] / 1e3);
    return 0;
}
