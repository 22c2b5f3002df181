// The LSM simulator core (no Python here): models, trials, the three step semantics, the membrane
// filter, closed loop and a small thread pool. Bindings live in lsm_py.cpp.
//
// Units: ms, mV, nA, nF. Every per-semantics constant (decay factors, propagators) is computed in
// Python (lsmarm.backends.native.step_constants) and passed in, so the numpy reference steppers use
// the very same doubles.
#pragma once

#include <atomic>
#include <cmath>
#include <cstdint>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <new>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace lsm {

enum Semantics : int { BEE = 0, EXACT = 1, SPINNAKER = 2 };
enum Mode : int { SINGLE = 0, PARALLEL = 1, SERIAL = 2, MONOLITHIC = 3 };

constexpr int DCHUNK = 8;  // synapses copied per spike by the branch-free delivery
// internal noise is drawn up to this many steps at a time (Trial::noise_block): the slow draws of
// both rows share one pass (closed loop against 1 row: -6 % per trial in a first A/B, within +-5 %
// in an order-balanced one; 4 rows were slower for five liquids, whose buffers then crowd the cache)
constexpr int NOISE_ROWS = 2;
constexpr int VW = 8;  // lanes of the widest per-neuron loop; per-neuron arrays are padded to a multiple
inline int64_t padded(int64_t n) { return (n + VW - 1) / VW * VW; }

// ------------------------------------------------------------------------------------------------
// Limits every entry point checks before it allocates (the bindings raise ValueError naming the value).
//
// VALUE_MAX bounds the magnitude of every number a model, a trial or a closed loop is given (weights,
// currents, voltages, noise, per-step gains, refractory periods, readout coefficients; 10^12 in the
// units of lsmarm.params, far beyond lsmarm.params' own ranges): with at most MAX_NEURONS neurons and
// the exact / spinnaker decay factors in [0, 1] (checked), no sum or product a step forms can then
// overflow, so a value turns non-finite only through the bee semantics' forward-Euler decay
// 1 - dt/tau_syn below -1 (a growing oscillation of ie / ii, which then stay non-finite); the trial
// checks its state every CHECK_EVERY steps and stops with NonFinite (Trial::check_state).
constexpr double VALUE_MAX = 1e12;
constexpr int64_t MAX_NEURONS = int64_t(1) << 28;        // synapse records hold target + padded(n) in 32 bits
constexpr int64_t MAX_SYNAPSES = (int64_t(1) << 31) - 64;  // CSR slots and records
constexpr int64_t MAX_DELAY_STEPS = 100000;
constexpr int64_t MAX_CELLS = int64_t(1) << 28;  // (neuron, delay) cells: CSR buckets and spinnaker ring slots
constexpr int MAX_THREADS = 1024;
constexpr int64_t CHECK_EVERY = 64;  // steps between two checks of a trial's state (Trial::check_state)

// a * b of non-negative sizes, or std::length_error naming `what` when it exceeds `limit`
int64_t checked_mul(int64_t a, int64_t b, int64_t limit, const char *what);

// A trial's state or output became NaN or infinite: which value (quantity, index), its value, the step
// after which it was found (0-based), and where the bindings add them, the trial of a batch and the
// liquid of a closed loop. The bindings raise lsmarm._kernel.NonFiniteError (ValueError and
// FloatingPointError) with message() and these as attributes.
struct NonFinite : std::runtime_error {
    int64_t step = -1;
    std::string quantity;  // "v", "ie", "ii", "command", "output"
    int64_t index = -1;    // neuron, or joint / output
    double value = 0.0;
    int liquid = -1;
    int64_t trial = -1;
    NonFinite(int64_t step_, const std::string &q, int64_t i, double v)
        : std::runtime_error("non-finite value"), step(step_), quantity(q), index(i), value(v) {}
    std::string message() const;
};

// Per-neuron arrays start on a 64-byte boundary: every 8-lane load and store of the vector loops then
// stays inside one cache line (a line-split access costs two)
template <class T>
struct Aligned64 {
    typedef T value_type;
    Aligned64() = default;
    template <class U>
    Aligned64(const Aligned64<U> &) {}
    T *allocate(size_t n) { return static_cast<T *>(::operator new(n * sizeof(T), std::align_val_t(64))); }
    void deallocate(T *p, size_t) { ::operator delete(p, std::align_val_t(64)); }
    template <class U>
    bool operator==(const Aligned64<U> &) const { return true; }
    template <class U>
    bool operator!=(const Aligned64<U> &) const { return false; }
};
template <class T>
using avec = std::vector<T, Aligned64<T>>;

// ------------------------------------------------------------------------------------------------
// Counter-based random numbers (noise.cpp). A word is a pure function of (stream key, counter):
// wyrand's output function applied to key + (counter + 1) * P0 (the wyrand stream started at key).
// Row r of n Gaussians (one per neuron, r = the step) uses the words r * ceil(n / 2) + i / 2: draw i
// takes the low 32 bits of its word when i is even and the high 32 bits when i is odd. A 32-bit draw
// u is a 256-layer ziggurat (Marsaglia & Tsang): layer u & 255, sign bit 8, magnitude u >> 9 (23
// bits, x = magnitude * w[layer] in float32, then widened to double); the rare draws that miss the
// fast test finish in double precision with extra words from a second stream at counters
// id * 64 + j (id = r * n + i, the draw's global index). Results therefore depend on (seed, step,
// neuron) only, never on threads, ISA or call order.

constexpr uint64_t WY_P0 = 0xa0761d6478bd642fULL;
constexpr uint64_t WY_P1 = 0xe7037ed1a0b428dbULL;

inline uint64_t splitmix(uint64_t z) {
    z += 0x9e3779b97f4a7c15ULL;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

inline uint64_t wy_at(uint64_t key, uint64_t n) {
    const uint64_t s = key + (n + 1) * WY_P0;
    const __uint128_t m = (__uint128_t)s * (s ^ WY_P1);
    return (uint64_t)(m >> 64) ^ (uint64_t)m;
}

// uniform in [0, 1) with 53 random bits
inline double u53(uint64_t r) { return (double)(r >> 11) * 0x1.0p-53; }

constexpr uint64_t DOMAIN_NOISE = 0x4e4f495345000001ULL;
constexpr uint64_t DOMAIN_EXTRA = 0x4e4f495345000002ULL;
constexpr uint64_t DOMAIN_RESET = 0x5245534554000003ULL;

inline uint64_t stream_key(uint64_t seed, uint64_t domain) { return splitmix(splitmix(seed) ^ domain); }

constexpr int ZIG_BITS = 8;                      // layer bits of a draw
constexpr int ZIG_LAYERS = 1 << ZIG_BITS;
constexpr uint32_t ZIG_SIGN = 1u << ZIG_BITS;    // the sign bit follows the layer
constexpr int ZIG_SHIFT = ZIG_BITS + 1;          // magnitude = u >> ZIG_SHIFT

struct Ziggurat {
    double x[ZIG_LAYERS + 1];  // layer edges, x[1] = R, x[0] = V / f(R) (base strip), x[256] = 0
    double f[ZIG_LAYERS + 1];  // exp(-x^2 / 2)
    float w[ZIG_LAYERS];       // x[i] * 2^-23 (float32)
    uint32_t k[ZIG_LAYERS];    // fast test: magnitude < k[i]  <=>  magnitude * w[i] < x[i + 1]
    uint64_t wk[ZIG_LAYERS];   // (k[i] << 32) | bits of w[i]: one 64-bit gather fetches both
    double r;
    Ziggurat();
};
extern const Ziggurat ZIG;

// AVX2 register compress: idx[m] lists the set bits of the 8-bit mask m first (lane order), for
// _mm256_permutevar8x32_epi32 (the noise's slow draws, the bee loop's spike list)
struct Compress8 {
    alignas(32) int32_t idx[256][8];
    Compress8();
};
extern const Compress8 COMPRESS8;
// b[m]: byte q = bit q of m (0 or 1): 8 spikes as 8 bools
struct SpikeBytes {
    uint64_t b[256];
    SpikeBytes();
};
extern const SpikeBytes SPIKE_BYTES;

// a 32-bit draw that missed the fast test (id: the draw's global index)
double gauss_slow(uint64_t key_extra, uint64_t id, uint32_t u);

// the standard normal of 32-bit draw u
inline double gauss_u32(uint64_t key_extra, uint64_t id, uint32_t u) {
    const unsigned idx = u & (ZIG_LAYERS - 1);
    const uint32_t mag = u >> ZIG_SHIFT;
    if (__builtin_expect(mag < ZIG.k[idx], 1)) {
        const double x = (double)((float)(int32_t)mag * ZIG.w[idx]);
        uint64_t b;
        __builtin_memcpy(&b, &x, 8);
        b ^= (uint64_t)(u & ZIG_SIGN) << (63 - ZIG_BITS);  // branch-free sign: to bit 63
        double y;
        __builtin_memcpy(&y, &b, 8);
        return y;
    }
    return gauss_slow(key_extra, id, u);
}

// ------------------------------------------------------------------------------------------------
// One static synapse as the delivery reads it: the offset of its target in Trial::syn and its weight.
// The weight is the same double either way (a float32 widens exactly); the 8-byte form halves the
// bytes a spike's synapses take (measured: delivery -20 %, whole open-loop trial -3 to -4 %).

struct SynRec32 {
    uint32_t code;
    float w;
    double weight() const { return (double)w; }
};
struct SynRec64 {
    uint32_t code, pad;
    double w;
    double weight() const { return w; }
};

// ------------------------------------------------------------------------------------------------
// A liquid with its input projection, ready to simulate (read-only while trials run).

struct Model {
    int sem = BEE;
    int64_t n = 0;            // neurons
    int64_t n_syn = 0;        // synapses
    int dmax = 0;             // largest delay in steps (bee: 0)
    int d1 = 1;               // dmax + 1
    std::vector<double> c;    // semantics constants (see step_constants in native.py)
    double dt = 2.0, v_rest = 0.0, v_thresh = 15.0;
    avec<double> tref;        // per neuron, padded: ms (bee) or ticks (spinnaker); unused by exact
    std::vector<uint8_t> inh; // per neuron
    // tref by type (bee): tref_typed when tref[i] == (inh[i] ? tref_i : tref_e) for every neuron, as a
    // LiquidSpec's tau_refrac always is; the AVX-512 bee loop then blends the two values by the
    // inhibitory bits inh_bits (neuron i = bit i % 8 of byte i / 8) instead of reading tref: one
    // per-neuron array fewer in a loop whose arrays do not all fit in L1 (each array streamed costs it
    // 3-5 % of an open-loop trial). Set by build().
    bool tref_typed = false;
    double tref_e = 0.0, tref_i = 0.0;
    avec<uint8_t> inh_bits;
    // bee: the refractory hold as a count of steps. The timer recursion of the bee semantics (lsmarm.params; on a spike
    // timer = tref; held while timer > 0; timer = (held ? timer : 0) - dt) holds a neuron for exactly
    // hold(tref) steps from its spike on, hold(tref) = how many of tref, tref - dt, (tref - dt) - dt, ...
    // (double arithmetic, as the recursion computes them) are > 0; so the bee loops keep a uint16
    // count per neuron (on a spike: hold; held while count > 0; count = held ? count - 1 : 0), the same
    // holds bit for bit, in a quarter of the double timer's bytes (-6 to -7 % per open-loop trial).
    uint16_t hold_e = 0, hold_i = 0;  // by type (tref_typed)
    avec<uint16_t> holdn;             // per neuron, padded (the generic loops)
    bool hold_ok = true;              // every hold below 65536 steps (else the bindings refuse the model)
    // recurrent synapses, CSR by (pre, delay): synapses of pre p with delay d are
    // [start[p*d1 + d], start[p*d1 + d + 1]), in their original order
    std::vector<int64_t> start;
    std::vector<int32_t> post;
    std::vector<double> w, U, D, F;
    // STP: exp(-(j dt)/F) and exp(-(j dt)/D) per CSR slot for j = 1 .. STP_TABLE (the same std::exp of the
    // same argument as deliver_stp computes when the time since the last spike is exactly j dt; slot-major,
    // F then D), built by build_stp_table
    static constexpr int STP_TABLE = 4;
    std::vector<double> stp_exp;
    void build_stp_table();
    std::vector<int64_t> orig;  // original synapse index of each CSR slot
    // the static synapses as delivery reads them, per CSR slot (+ DCHUNK padding): target code (post,
    // + padded(n) when pre is inhibitory: the offset of the target in Trial::syn) and weight. When
    // every weight is a float32 value widened (Bee's liquids), 8-byte records (rec32), else 16 (rec64).
    bool w32 = false;
    std::vector<SynRec32> rec32;
    std::vector<SynRec64> rec64;
    bool stp = false;
    bool reset_redraw = false;  // exact: reset voltage redrawn from U[vr_lo, vr_hi) at every spike
    // exact, Brian 1.4 as it ran (lsmarm.params, refractory "brian1.4"): no hold; a neuron that spiked at
    // step j may spike at step k only when next_allowed = j b14_dt + b14_gap <= k b14_dt (Brian 1.4's float
    // test, times in seconds); with reset_redraw one reset value per step for every neuron spiking in it
    bool b14 = false;
    double b14_dt = 0.0, b14_gap = 0.0;
    double vr_lo = 0.0, vr_hi = 0.0;
    // input projection (CSR by input neuron)
    int64_t n_inputs = 0;
    int G = 0;  // groups (active indices per step)
    std::vector<int64_t> in_start;
    std::vector<int32_t> in_post;
    std::vector<double> in_w;
    std::vector<int64_t> in_base;  // first target of input u when its targets are contiguous, else -1
    // the weights of the contiguous inputs as windows of one pool: input u adds in_pool[in_off[u] + j]
    // to target in_base[u] + j. Population codes repeat one tuning curve shifted (every row of the
    // Baxter code is a window of one 299-value profile), so the pool stays in L1 where the rows took
    // 720 KB.
    std::vector<double> in_pool;
    std::vector<int64_t> in_off;
    void index_inputs();
    // the membrane filter's decay over one step, exp(-dt/tau) as numpy computes it
    // (lsmarm.readout.filter_decay): the filter is x = x * fdecay + spike
    double fdecay = 0.0;

    void build(const int64_t *pre, const int64_t *post_, const double *w_, const int64_t *dsteps, const double *U_,
               const double *D_, const double *F_, int64_t S);
};

// Everything one trial starts from (pointers stay owned by the caller for the trial's life).
// Trial::reset checks it against the model (std::invalid_argument): every per-neuron row n long, the
// masks n and n_syn long (or empty), at least one noise / reset row of n columns when given.
struct TrialConfig {
    std::vector<double> v_init, i_offset, v_reset;
    uint64_t seed = 0;
    double sigma = 0.0;
    const double *noise = nullptr;  // (noise_rows, noise_cols) nA, row k used in step k, last row repeats
    int64_t noise_rows = 0, noise_cols = 0;
    const double *resets = nullptr;  // (reset_rows, reset_cols) mV reset values of spikes in step k
    int64_t reset_rows = 0, reset_cols = 0;
    std::vector<uint8_t> synapse_alive;  // (S,) in original order, empty = intact
    std::vector<uint8_t> neuron_alive;   // (n,), empty = intact
};

// std::invalid_argument unless cfg fits model (see TrialConfig); Trial::reset starts with it
void check_config(const Model &model, const TrialConfig &cfg);

struct LoopArgs;

// a synapse's STP state (u, x), the step of its last delivery (STP_NEVER before the first) and its U,
// in one record: a delivery reads them together
constexpr int64_t STP_NEVER = INT64_MIN / 4;
struct StpState {
    double u, x;
    int64_t kl;
    double U;
};

// this step's spike list: ascending neuron indices in a buffer of padded(n) + VW slots (the vector
// loops store whole lanes past the end), no per-step allocation or clearing
struct SpikeList {
    std::vector<int32_t> buf;
    int64_t cnt = 0;
    const int32_t *begin() const { return buf.data(); }
    const int32_t *end() const { return buf.data() + cnt; }
    int64_t size() const { return cnt; }
};

struct Trial {
    const Model *M = nullptr;
    int64_t k = 0;  // index of the next step
    avec<double> v, timer, ioff, vr;  // timer: exact and spinnaker
    avec<uint16_t> hold;  // bee: the steps each neuron is still held for (Model::hold_e)
    avec<double> syn;  // the synaptic currents: ie = syn[0, padded(n)), ii = syn[padded(n), 2 padded(n))
    double *pie() { return syn.data(); }
    double *pii() { return syn.data() + padded(M->n); }
    const double *pie() const { return syn.data(); }
    const double *pii() const { return syn.data() + padded(M->n); }
    avec<int64_t> amask;  // -1 alive, 0 dead (and the padding lanes)
    bool all_alive = true;       // every lane alive (n a multiple of VW, no neuron killed)
    avec<int64_t> sflag;  // spike mask of this step
    std::vector<double> w_eff;  // damaged weights (CSR order, + DCHUNK padding) or empty
    std::vector<SynRec32> rec32_eff;  // damaged delivery records (the model's type) or empty
    std::vector<SynRec64> rec64_eff;
    std::vector<SynRec32> drec32;  // deliver_list's per-step list of this step's synapses
    std::vector<SynRec64> drec64;
    const double *w = nullptr;
    const SynRec32 *rec32 = nullptr;  // the model's records or the damaged ones
    const SynRec64 *rec64 = nullptr;
    std::vector<StpState> stp;          // STP state per CSR synapse
    std::vector<int32_t> sidx;          // deliver_stp's list of a step's synapses (n_syn + DCHUNK)
    std::vector<std::vector<int32_t>> hist;  // exact: spike lists of the last d1 steps
    SpikeList spikes;                        // this step's spikes (ascending); the previous step's for bee
    avec<double> rbe, rbi;                 // spinnaker ring buffers (R x n)
    int R = 1;
    const double *noise = nullptr;
    int64_t noise_rows = 0;
    double sigma = 0.0;
    uint64_t kn = 0, kx = 0, kr = 0;
    avec<double> nbuf;       // noise_block rows of padded(n) noise, from step nrow0 on
    int64_t nrow0 = -1;
    // rows drawn at a time (1 .. NOISE_ROWS; the same values): the open loop draws 1 (its states and
    // raster rows crowd the cache; in-process A/B against 2: -4 to -9 % per trial), the closed
    // loop 2 (+1.6 to 2.3 % with 1)
    int noise_block = NOISE_ROWS;
    const double *resets = nullptr;
    int64_t reset_rows = 0;
    // membrane filter (lsmarm.readout.filter_states): the read after the last step, x = x * fdecay +
    // spike per step (0 before the first spike; a dead neuron stays 0)
    avec<double> fx;

    // AVX-512 loops: this step's spikes also as bits (neuron i = bit i % 8 of byte i / 8; 8 spare bytes);
    // bits_ok: this step's loop wrote them (the other loops leave only the list, and the passes that
    // read the spikes use whichever this step has)
    avec<uint8_t> smask;
    bool bits_ok = false;

    void reset(const Model &model, const TrialConfig &cfg);
    // a copy of this trial's state (pointers into its own damaged records re-pointed at the copy's)
    Trial snapshot() const;
    // NonFinite naming the first neuron whose v, ie or ii is NaN or infinite, and step k - 1 (the step
    // just done); nothing when all are finite (a branch-free test of the three arrays first)
    void check_state() const;
    // T more steps of (T, G) inputs with the state checked after every one: how a run whose periodic
    // check failed finds the first step (from a snapshot or a fresh reset of the run's start)
    void replay_checked(const int64_t *active, int64_t T);
    // one step with G active input indices (validated by the caller): fills `spikes`, feeds the
    // filter and, when given, writes the filter's read after the step to frow (n,) and the step's
    // spikes as bools to srow (n,). The bee loop on AVX-512 does all of it in its own pass over the
    // neurons; the other loops in passes after it (the same values). frow rows may be written with
    // streaming stores, which are not ordered with later stores: call store_fence() once after the
    // last step, before another thread may read them.
    void advance(const int64_t *active, double *frow = nullptr, bool *srow = nullptr);
    void step(const int64_t *active) { advance(active); }
    // this step's spikes as a bool row (n,): every entry written
    void spike_row(bool *row) const;
    // the filter's read after the last step (n,)
    void read_all(double *out) const;
    void collect_spikes_public() { collect_spikes(); }

   private:
    void noise_row(const double *&nz);
    bool step_bee(const int64_t *active, const double *nz, double *frow, bool *srow);
    void step_exact(const int64_t *active, const double *nz);
    void step_spinnaker(const int64_t *active, const double *nz);
    void deliver_list(const int32_t *list, int64_t cnt, int d);
    void deliver_stp(const int32_t *list, int64_t cnt, int d);
    void add_input(const int64_t *active, double *target);
    void collect_spikes();
    void feed_pass();
    struct LoopArgs loop_args(const double *nz, double *frow, bool *srow);
};

// ISA of the vector loops: 2 = AVX-512 (F, DQ, VL, BW, with BMI2 and AVX2), 1 = AVX2, 0 = SSE2 (same results);
// set_isa(-1) = the best the CPU has
int isa_level();
// orders the streaming stores of advance()'s frow rows before every later store (an sfence)
void store_fence();
bool set_isa(int level);

// rows row0 .. row0 + rows - 1 of n Gaussians times sigma, row r at out + r * stride (stride >= n):
// out[i] = sigma * N(0, 1) of draw i of its row (see above); vectorised where the CPU allows, the
// same bits on every ISA
void gauss_rows(uint64_t kn, uint64_t kx, uint64_t row0, int64_t rows, int64_t n, int64_t stride, double sigma,
                double *out);

// rows step0 .. step0 + steps - 1 (stride n) with the streams of `seed`
void fill_noise(uint64_t seed, int64_t step0, int64_t steps, int64_t n, double sigma, double *out);
// the benchmark floor of a trial of n neurons: its Gaussian noise drawn as a trial draws it (noise_rows
// steps at a time: 1 in the open loop, NOISE_ROWS in the closed loop), plus
// per step one branch-free pass over the arrays a bee step reads (v, hold, ie, ii, i_offset,
// noise, v_reset; tref by type, a constant) and writes (v, hold, ie, ii), on the widest ISA; returns a checksum
double floor_trial(int64_t n, int64_t steps, uint64_t seed, double sigma, int noise_rows = NOISE_ROWS);

// numpy's np.random.default_rng(seed).uniform(lo[j], hi[j], n) for j = 0 .. k - 1 in turn (one generator),
// bit for bit, into out (k, n) (numpy_rng.cpp)
void numpy_uniforms(uint64_t seed, const double *lo, const double *hi, int64_t k, int64_t n, double *out);

// numpy's standard-normal ziggurat tables (read from numpy itself: spinnaker/emulator.py, _zig_tables)
struct ZigTables {
    uint64_t ki[256];
    double wi[256], fi[256];
};

// numpy Generator(PCG64).standard_normal from the PCG64 (state, inc): fill() draws the next n in order; state() is the
// generator's state after the draws so far (numpy_rng.cpp)
class NormalStream {
   public:
    NormalStream(__uint128_t state, __uint128_t inc, const ZigTables &z);
    ~NormalStream();
    void fill(double *out, int64_t n);
    __uint128_t state() const;

   private:
    struct Impl;
    std::unique_ptr<Impl> p_;
};

// reset draws lo + (hi - lo) * U[0,1) for counters step*n + i
void fill_resets(uint64_t seed, int64_t step, int64_t n, double lo, double hi, double *out);

// ------------------------------------------------------------------------------------------------
// closed loop

struct ClosedLoop {
    int mode = PARALLEL;
    int L = 1;        // liquids
    int J = 1;        // joints = code groups
    int64_t steps = 1;
    int64_t M = 1;    // input neurons per group
    std::vector<double> grid;  // J x M
    bool grid_sorted = true;
    std::vector<avec<double>> coef;          // per readout (J x N_r) row-major, monolithic: one over sum N
    int64_t n_total = 0;                      // sum of the liquids' N (the monolithic readout's N_r)
    std::vector<double> intercept;           // readouts x J
    std::vector<double> bias, range, start;  // J
    std::vector<uint8_t> alive;              // L
};

// trials must be reset already; command (steps+1, J); outputs (steps, R, J) or null where R = L or 1
// (monolithic); spikes[l] (steps, n_l) bool or null. Every step's outputs and command are checked, and
// every `check_every` steps (and after the last) each liquid's state: NonFinite (liquid set) on the
// first non-finite one found
void run_closed_loop(const ClosedLoop &cl, std::vector<Trial> &trials, double *command, double *outputs,
                     const std::vector<uint8_t *> &spikes, int64_t check_every = CHECK_EVERY);

// A liquid the closed loop can step besides the kernel's Trial (the SpiNNaker emulator's core with its host
// link and membrane filter, native/spinnaker_core.cpp): advance by one step with J active input indices
// (-1 none), writing its spikes row when srow is not null; read() is the (size(),) filter read after it
struct LoopLiquid {
    virtual ~LoopLiquid() = default;
    virtual int64_t size() const = 0;
    virtual void advance(const int64_t *active, uint8_t *srow) = 0;
    virtual const double *read() const = 0;
};

// the same loop (the same host arithmetic: encoding, readout dot products, modes) over other liquids
void run_closed_loop(const ClosedLoop &cl, const std::vector<LoopLiquid *> &liquids, double *command, double *outputs,
                     const std::vector<uint8_t *> &spikes);

int64_t encode_index(const double *grid, int64_t M, bool sorted, double value);

// out[j] = C[j] . x (C: J x n row-major) summed as every closed loop of the kernel sums its readout (8
// interleaved fused multiply-add partial sums per output by neuron index mod 8, combined pairwise): the
// same bits on every instruction set; the host loop (lsmarm.backends.hostloop) uses it too
void readout_dots(const double *x, const double *C, int J, int64_t n, double *out);

// the chapter-3 closed loop (lsmarm.robots.planar2dof.TorquePlant + ReachInputMap, mode single): one liquid,
// six input groups (x_dest, y_dest, theta1, theta2, tau1, tau2), the planar arm integrated by RK4 with the
// step's torque held. Step k: encode targets[min(k, R - 1)], theta = state[k - delay] (silent for k < delay),
// the previous output (start at k = 0); step the liquid; out = bias + (fx . coef + intercept) * range; for
// k > 0 integrate the arm `substeps` RK4 steps of h seconds (the same operations as planar2dof._rk4_step)
struct TorqueLoop {
    int64_t steps = 1, M = 1, R = 1, delay = 0;
    int substeps = 1;
    double h = 0.0;
    std::vector<double> grid;  // 6 x M
    bool grid_sorted = true;
    avec<double> coef;          // 2 x n
    double intercept[2] = {0, 0}, bias[2] = {0, 0}, range[2] = {1, 1}, start[2] = {0, 0};
    double q0[2] = {0, 0}, qd0[2] = {0, 0};
    std::vector<double> targets;  // R x 2
    double arm[8] = {0};          // L1, L2, LC1, LC2, M1, M2, I1, I2
};

// trial reset already; command (steps + 1, 2), states (steps + 1, 4), spikes (steps, n) bool or null
void run_torque_loop(const TorqueLoop &tl, Trial &trial, double *command, double *states, uint8_t *spikes);

// run fn(i) for i in [0, n) on `threads` workers; rethrows the first exception
void parallel_for(int64_t n, int threads, const std::function<void(int64_t)> &fn);

}  // namespace lsm
