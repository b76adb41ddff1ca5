/* A QEMU TCG plugin (the 7.2 plugin API, version 1) that counts the guest instructions of each
 * step of tests/c/cortex_m/harness.c built with BENCH: between every execution of the
 * instruction at `begin` and the next at `end` (the addresses of mnekf_bench_begin and
 * mnekf_bench_end). The first pair, with nothing between, is the markers' own cost, taken off
 * the others. At exit it writes "steps N mean M worst W markers K" through QEMU's log.
 *
 * Debian's QEMU ships no plugin header, so the few declarations it uses are written here from
 * the API's documentation (include/qemu/qemu-plugin.h of QEMU 7.2). Build:
 *   cc -shared -fPIC -O2 -o qemu_insn.so qemu_insn.c */
#include <inttypes.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef uint64_t qemu_plugin_id_t;
typedef struct qemu_info_t qemu_info_t;
struct qemu_plugin_tb;
struct qemu_plugin_insn;
enum qemu_plugin_cb_flags { QEMU_PLUGIN_CB_NO_REGS };
enum qemu_plugin_op { QEMU_PLUGIN_INLINE_ADD_U64 };
typedef void (*qemu_plugin_vcpu_tb_trans_cb_t)(qemu_plugin_id_t id, struct qemu_plugin_tb *tb);
typedef void (*qemu_plugin_vcpu_udata_cb_t)(unsigned int vcpu_index, void *userdata);
typedef void (*qemu_plugin_udata_cb_t)(qemu_plugin_id_t id, void *userdata);

void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t id, qemu_plugin_vcpu_tb_trans_cb_t cb);
size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb *tb);
struct qemu_plugin_insn *qemu_plugin_tb_get_insn(const struct qemu_plugin_tb *tb, size_t idx);
uint64_t qemu_plugin_insn_vaddr(const struct qemu_plugin_insn *insn);
void qemu_plugin_register_vcpu_insn_exec_inline(struct qemu_plugin_insn *insn, enum qemu_plugin_op op, void *ptr,
                                                uint64_t imm);
void qemu_plugin_register_vcpu_insn_exec_cb(struct qemu_plugin_insn *insn, qemu_plugin_vcpu_udata_cb_t cb,
                                            enum qemu_plugin_cb_flags flags, void *userdata);
void qemu_plugin_register_atexit_cb(qemu_plugin_id_t id, qemu_plugin_udata_cb_t cb, void *userdata);
void qemu_plugin_outs(const char *string);

__attribute__((visibility("default"))) int qemu_plugin_version = 1;

static uint64_t begin_at, end_at;       /* the markers' addresses */
static uint64_t executed;               /* instructions so far (one vCPU) */
static uint64_t started, markers, total, worst, steps;
static int calibrated;

static void on_begin(unsigned int vcpu, void *data)
{
    (void)vcpu, (void)data;
    started = executed;
}

static void on_end(unsigned int vcpu, void *data)
{
    (void)vcpu, (void)data;
    const uint64_t count = executed - started;
    if (!calibrated) {
        markers = count;
        calibrated = 1;
        return;
    }
    const uint64_t step = count - markers;
    total += step;
    if (step > worst) worst = step;
    steps++;
}

static void translated(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    (void)id;
    for (size_t i = 0; i < qemu_plugin_tb_n_insns(tb); i++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        const uint64_t at = qemu_plugin_insn_vaddr(insn);
        /* the marker's callback first: it reads the count before its own instruction is added */
        if (at == begin_at) qemu_plugin_register_vcpu_insn_exec_cb(insn, on_begin, QEMU_PLUGIN_CB_NO_REGS, NULL);
        if (at == end_at) qemu_plugin_register_vcpu_insn_exec_cb(insn, on_end, QEMU_PLUGIN_CB_NO_REGS, NULL);
        qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64, &executed, 1);
    }
}

static void finished(qemu_plugin_id_t id, void *data)
{
    char line[160];
    (void)id, (void)data;
    snprintf(line, sizeof line, "steps %" PRIu64 " mean %.1f worst %" PRIu64 " markers %" PRIu64 "\n", steps,
             steps ? (double)total / (double)steps : 0.0, worst, markers);
    qemu_plugin_outs(line);
}

__attribute__((visibility("default"))) int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info,
                                                               int argc, char **argv)
{
    (void)info;
    for (int i = 0; i < argc; i++) {
        if (strncmp(argv[i], "begin=", 6) == 0) begin_at = strtoull(argv[i] + 6, NULL, 0);
        if (strncmp(argv[i], "end=", 4) == 0) end_at = strtoull(argv[i] + 4, NULL, 0);
    }
    if (!begin_at || !end_at) {
        fprintf(stderr, "qemu_insn: expected begin=ADDRESS,end=ADDRESS\n");
        return -1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, translated);
    qemu_plugin_register_atexit_cb(id, finished, NULL);
    return 0;
}
