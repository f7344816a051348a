// The DEM engine: bodies, contacts and a velocity Verlet step, in a fixed order that does
// not depend on the thread count. Knows nothing about files. See MODEL.md for the physics.
#pragma once
#include <algorithm>
#include <cstdint>
#include <exception>
#include <limits>
#include <utility>
#include <vector>

#include "engine/bodies.hpp"
#include "engine/contact_list.hpp"
#include "engine/kick_drift.hpp"
#include "engine/model.hpp"
#include "engine/pair_forces.hpp"
#include "engine/pass_flag.hpp"
#include "engine/state_health.hpp"
#include "engine/team_barrier.hpp"
#include "engine/thread_shares.hpp"

namespace dragsim {

// Forces on the tracer and the x-momentum sinks, at the last force evaluation.
struct ForceBalance {
  double tracer_contact_x = 0.0, tracer_contact_y = 0.0;  // contacts on the tracer
  double wall_x = 0.0;    // tangential wall forces on all bodies, along x
  double plate_x = 0.0;   // plate friction on all bodies, along x (last half-kick)
};

// What a sample of a run reads at the end of a step (the tracer's line of tracer.csv): the
// tracer's state (NaN without one), the forces on it and on the bed, and the grains'
// centre-of-mass velocity.
struct StepSample {
  long step = 0;
  double time = 0.0;
  double x = 0.0, y = 0.0;  // x unwrapped: x + box_x * image_x
  double vx = 0.0, vy = 0.0, omega = 0.0;
  ForceBalance forces;
  double grains_vx = 0.0, grains_vy = 0.0;
};

// Everything a step reads, for checkpoints and exact restarts. Springs are listed by
// (first, second) id pair, non-zero ones only, in canonical order.
struct TangentialSpring {
  std::uint32_t first, second;
  double xi;
};
struct ExternalForce {
  std::uint32_t body;
  double fx, fy;
};
struct EngineState {
  long step = 0;
  Bodies bodies;
  PageArray<double> wall_spring_bottom, wall_spring_top;
  std::vector<TangentialSpring> springs;
  std::vector<ExternalForce> external;  // the constant forces included in bodies.fx/fy
  double tracer_contact_x = 0.0, tracer_contact_y = 0.0;
};

// Wall ids in contact changes (bodies use their own ids).
constexpr std::uint32_t kBottomWall = 0xFFFFFFFEu;
constexpr std::uint32_t kTopWall = 0xFFFFFFFFu;

struct ContactChange {
  std::uint32_t first, second;  // first < second, or (body, wall id)
  bool begin;                   // true: the contact formed; false: it broke
};
struct ChainContact {
  std::uint32_t first, second;
  double normal_force, tangential_force;  // along n (repulsive > 0) and t = e_z x n
};
// A body on a flat wall: n = +e_y at the bottom wall, -e_y at the top one; t = e_z x n.
struct WallContact {
  std::uint32_t body, wall;               // wall: kBottomWall or kTopWall
  double normal_force, tangential_force;  // the wall's force on the body along n and t
};

// How a step ends. kick_pending leaves its second half-kick to the next step, which does it
// in the same pass over the bodies as its own first half-kick: the same operations in the
// same order, so the same bits as complete steps, with one pass over the bodies less per
// step. Until then velocities are half a step behind, so everything that reads them
// (bodies(), energies, momenta, force_balance, snapshot, digest) refuses: call
// complete_kick() first. A Bodies reference taken earlier is not checked: fetch bodies()
// again after each step. Contact changes, force chains, overlaps, separations and the
// elastic energy need no velocities and may be read.
enum class StepEnd { complete, kick_pending };

class Simulation {
 public:
  // bodies: body 0 is the tracer when has_tracer. Forces are evaluated at once, so the
  // first half-kick of the first step uses F(x0, v0).
  Simulation(const Model& model, Bodies bodies, bool has_tracer, int threads = 1);

  // Continues exactly from a saved state: no force evaluation, so the next step is
  // bitwise the step the saved run would have taken. If the model's tracer force differs
  // from the saved one (a branch), the stored force is adjusted by the difference.
  static Simulation restore(const Model& model, EngineState state, bool has_tracer, int threads = 1);
  EngineState snapshot() const;

  void step(StepEnd end = StepEnd::complete) { advance(1, end); }
  // `steps` steps in one parallel region (one start of the thread team instead of one per
  // step): all but the last leave their second half-kick pending, the last ends as `end`
  // says. The same bits as `steps` calls of step(). The threads' shares move only between
  // calls (engine/thread_shares.hpp).
  void advance(long steps, StepEnd end = StepEnd::complete);
  // The same, and a StepSample of each step of them that is a multiple of `sample_every`
  // (samples()), taken inside the step's pass over the bodies: so a run that samples every
  // 10 steps need not end an advance (and a pass) there. The same values as sample() after
  // an advance that ends at that step, bit for bit. A sample step that ends the advance
  // must end it complete.
  void advance(long steps, StepEnd end, long sample_every);
  // The samples of the last advance(), in step order.
  const std::vector<StepSample>& samples() const { return samples_; }
  // The sample of the state now (a complete step).
  StepSample sample() const;
  // `steps` steps, and the engine complete at the end.
  void run(long steps);
  // Does the second half-kick a kick_pending step left (nothing if none is pending).
  void complete_kick();
  bool kick_pending() const { return kick_pending_; }

  // A constant extra force on one body (the tracer's F_ex is one; tests add loads). A
  // pending second half-kick is done first, with the force it was computed for.
  void add_external_force(std::uint32_t body, double fx, double fy);
  void set_threads(int threads);
  // Whether the threads' shares follow their speeds (engine/thread_shares.hpp; on by
  // default). The bits are the same either way.
  void set_load_balancing(bool on);
  // Fixes the threads' shares at these cuts, in blocks of kSumBlock bodies (cuts.front() 0,
  // cuts.back() the block count, one more cut than threads): `cuts` for the bodies' phase
  // of a step, `pair_cuts` (the same if empty) for its pair forces, by first body. Tests
  // use it to show that the bits do not depend on the split. Balancing is off until
  // set_load_balancing(true).
  void fix_thread_shares(const std::vector<long>& cuts, const std::vector<long>& pair_cuts = {});
  const std::vector<long>& thread_share_cuts() const { return body_shares_.cuts(); }
  const std::vector<long>& pair_share_cuts() const { return pair_shares_.cuts(); }
  // Bodies per chunk of a step's force pass (advance()), in blocks of kSumBlock. The bits
  // are the same for any size: tests cut the pass into many pieces with small chunks.
  void set_pass_chunk(long blocks);
  // Whether a team thread that waits at a step's vote computes its next pass's first pairs
  // meanwhile (Headstart; on by default). The bits are the same either way.
  void set_headstart(bool on) { use_headstart_ = on; }
  // Whether the step's vector kick and gather skip the bodies' omega and torque, which stay
  // +0 in a scene without tangential forces that starts with them +0
  // (spins_are_zero_for_good()). On where it applies; `on` = false makes the step read and
  // write them all, `on` = true asks again (granted only where it applies). The bits are the
  // same.
  void set_spin_skipping(bool on);
  bool skips_spins() const { return spins_stay_zero_; }
  // Since construction: pairs computed ahead by waiting threads, and head starts put back
  // before a rebuild (tests check that both happen).
  struct HeadstartCounts {
    long pairs = 0, undone = 0;
  };
  HeadstartCounts headstart_counts() const;
  // 32 blocks (2048 bodies, about 0.5 MB of a step's data) was the fastest of 512 to 8192
  // bodies and the whole share at 971k grains on one thread (tests/bench/profile.md).
  static constexpr long kDefaultPassChunkBlocks = 32;
  // The vector kernel (bitwise equal results; automatic picks the widest the CPU has):
  // avx2 is the pair loop's, avx512 both the pair loop's and the kick-drift's.
  void set_pair_kernel(PairKernel kernel) { kernel_ = resolve_pair_kernel(kernel); }
  // The AVX-512 pair loop asks for the pair arrays and the incidence list ahead from this
  // many bodies on (default kPrefetchPairsFrom, where they come from DRAM). Never a change
  // of values: tests turn it on for small scenes to run that path.
  void set_pair_prefetch_from(long bodies) { prefetch_pairs_from_ = bodies; }
  // One thread keeps the pair forces of a pass in a ring of slots that stays in cache
  // (engine/pair_ring.cpp) from this many bodies on (default kPairRingFrom). Never a change
  // of values: tests turn it on for small scenes to run that path.
  void set_pair_ring_from(long bodies);
  bool pair_ring_on() const { return ring_.on; }
  long pair_ring_slots() const { return ring_.on ? ring_.mask + 1 : 0; }  // the ring's, not its runs'
  std::size_t pair_ring_runs() const { return ring_.runs.size(); }
  PairKernel pair_kernel() const { return kernel_; }

  const Model& model() const { return model_; }
  const Bodies& bodies() const {
    require_complete("bodies");
    return bodies_;
  }
  const ContactList& contacts() const { return contacts_; }
  bool has_tracer() const { return has_tracer_; }
  long step_count() const { return step_; }
  double time() const { return step_ * model_.dt; }
  int threads() const { return threads_; }

  ForceBalance force_balance() const;
  // Mass-weighted mean velocity of the grains (all bodies but the tracer).
  void grain_mean_velocity(double& vx, double& vy) const;
  double kinetic_energy() const;        // translational + rotational, all bodies
  double elastic_energy() const;        // normal and tangential springs, walls included
  // Over touching pairs and walls; `body` (optional) gets one body of the worst contact.
  double largest_overlap(std::uint32_t* body = nullptr) const;
  // Whether the state has blown up (engine/state_health.hpp), scanned by the team, each
  // thread over its own shares; the overlap is measured only when it may exceed the limit.
  // The same answer for any thread count and shares.
  StateHealth health(double overlap_limit) const;
  long touching_pairs() const;
  // Minimum-image separation r_i - r_j (periodic x, and y when periodic).
  void separation(std::uint32_t i, std::uint32_t j, double& dx, double& dy) const {
    dx = minimum_image(bodies_.x[i] - bodies_.x[j], model_.box_x);
    const double dy_raw = bodies_.y[i] - bodies_.y[j];
    dy = model_.y_boundary == YBoundary::periodic ? minimum_image(dy_raw, model_.box_y) : dy_raw;
  }
  // Contacts that formed or broke in the last step, pairs in canonical order then walls.
  void contact_changes(std::vector<ContactChange>& out) const;
  // The same for one step of the last advance(), when the changes are listed (below);
  // otherwise only the last step's are known. Another step throws std::out_of_range.
  void contact_changes(long step, std::vector<ContactChange>& out) const;
  // Collect the changes inside each step, thread by thread (cheaper than a scan of every
  // flag afterwards when they are wanted at every step, as the event stream does), for
  // every step of an advance().
  void list_contact_changes(bool on);
  // Every contact now, as "begin" records in the same order (the start of a stream).
  void current_contacts(std::vector<ContactChange>& out) const;
  // Every touching body pair with its forces (the force-chain network), canonical order.
  // Forces come from the last evaluation: a freshly restored engine has none until it steps.
  void force_chain(std::vector<ChainContact>& out) const;
  // Every body touching a wall, with the wall's force from the last evaluation: the body's
  // force less its pair forces (summed as the step sums them) and its constant forces, so
  // exact to round-off. No step stores wall forces: only observers need them. A restored
  // engine has no evaluation until it steps: then this throws std::logic_error.
  void wall_contacts(std::vector<WallContact>& out) const;

  // Bytes the engine holds in its arrays (bodies, contact list, buffers), by capacity.
  std::size_t memory_bytes() const;

  // 64-bit digest of the full dynamic state in particle-id order (no timing in it).
  std::uint64_t state_digest() const;

 private:
  struct RestoreTag {};
  Simulation(const Model& model, Bodies bodies, bool has_tracer, int threads, RestoreTag);
  void restore_touching_flags();
  void drop_springs_of_contacts_apart();  // after restore_touching_flags()
  // The list of a new or restored engine, at run.skin. A step's rebuild is
  // rebuild_contacts_in_team, which may choose an adaptive skin (list_skin).
  void rebuild_contacts();
  // A step's rebuild, by every thread of the team (advance()); a throw ends in `failure`.
  void rebuild_contacts_in_team(long s, std::exception_ptr& failure, long& failed_at);
  // The skin of the next build; after_drift: the bodies drifted since the last one, so an
  // adaptive skin can be chosen from how far (otherwise run.skin).
  double list_skin(bool after_drift) const;
  void after_list_rebuild();
  // The pair loop's arguments for the whole list, and the chosen kernel on them.
  PairForceArgs pair_force_args();
  template <bool Friction>
  void run_pair_kernel(const PairForceArgs& a, long begin, long end) const;
  // The pair ring (engine/pair_ring.cpp).
  void set_up_pair_ring();
  PairForceArgs ring_args(PairForceArgs a, long from, long slot, bool friction);
  long ring_pair_of(std::uint32_t body, std::uint32_t slot) const;
  void ring_run_forces(std::size_t run, bool friction);
  void copy_ring_to_pair_buffers(long begin, long end);
  double largest_squared_drift(long begin, long end) const;
  // Body i's overlap with the nearer wall (negative when apart): largest_overlap() and
  // health() must compare the same value.
  double wall_overlap(std::size_t i) const {
    return std::max(bodies_.radius[i] - bodies_.y[i], bodies_.y[i] + bodies_.radius[i] - model_.box_y);
  }
  void sum_grain_momentum();

  // What a force pass does for each body after its forces (advance()).
  // sampled_kick_drift: the second half-kick with its sums (half_kick), the tracer's state
  // kept for a sample, then the next first half-kick and drift.
  enum class AfterForces { nothing, half_kick, kick_drift, sampled_kick_drift };
  // The forces of the calling thread's share and then `next`, chunk by chunk; called by
  // every thread of the team (it holds barriers). Returns the rebuild vote after a drift.
  // `pass` numbers the pass (the same on every thread): a team's threads tell each other
  // with it that their early pairs are done.
  bool force_pass(AfterForces next, std::uint64_t pass);
  // The calling thread's early pairs (below), found again if its shares or the list changed.
  const std::vector<std::pair<long, long>>& early_pairs(Share share, Share pairs);
  // Before a team thread's first gather of pass `pass`: every other thread's early pairs are done.
  void wait_for_early_pairs(std::uint64_t pass);
  template <bool Friction> void pair_forces(long begin, long end);
  void list_pair_changes(long begin, long end, std::vector<ContactChange>& out) const;
  // The index of the body's first pair as first body (of the first pair after it if none);
  // `from` is a pair index not above the answer. From block_first_pair_ for a body that
  // starts a block (every share and chunk end), else a search from `from`.
  long first_pair_of(long body, long from = 0) const;
  // Per body, its pair forces by ascending partner id, then walls and torque.
  // Spins = false: the torque, +0 for good (spins_stay_zero_), is not stored.
  template <bool Friction, bool Walls, bool Spins> [[gnu::noinline]] void gather_forces(long begin, long end);
  void add_constant_forces(long begin, long end);
  template <bool PlateFriction> void half_kick(long begin, long end);
  template <bool PlateFriction, bool FinishPendingKick> double kick_drift(long begin, long end);
  KickDriftArgs kick_drift_args();  // the body loops' arrays and constants
  bool vector_kicks() const;        // whether the AVX-512 kick-drift takes the groups of eight
  // A sampled step's bodies [begin, end) (engine/half_kick.cpp): the same operations as
  // half_kick, the tracer's state kept for the sample, then kick_drift<PlateFriction, false>.
  template <bool PlateFriction> double sampled_kick_drift(long begin, long end);
  // Per thread: each body's products for half_kick's sums, from a sampled step's vector
  // loop (a chunk's worth, sized before the steps by reserve_sample_scratch).
  struct alignas(64) SampleScratch {
    std::vector<double> momentum_x, momentum_y, plate_fx;
  };
  template <bool PlateFriction> void add_sample_sums(long begin, long end, const SampleScratch& s);
  void reserve_sample_scratch(bool sampled);  // before an advance that samples: may throw
  std::size_t sample_scratch_bytes() const;
  // Whether some body has moved far enough for a list rebuild; every thread of the team
  // calls it (a barrier) and gets the same answer.
  // `next_pass` numbers the pass that follows (its first pairs may get a head start).
  bool drift_vote(Share share, double fastest, std::uint64_t next_pass);
  void require_complete(const char* what) const;
  Share own_share() const;   // the calling thread's bodies (body_shares_)
  Share pair_share() const;  // the bodies whose pairs it computes (pair_shares_)
  // A barrier of the team, left out of the thread's busy time, that returns whether any
  // thread's `mine` was true (the same answer on every thread).
  bool team_vote(bool mine);
  struct Headstart;
  // The calling thread's next pass (`pass`) begins with its first chunk's pairs: makes ready
  // its head start on them (Headstart) for the wait at the vote.
  void prepare_headstart(Headstart& h, std::uint64_t pass);
  // Computes up to kHeadstartPairs more of those pairs; false when none is left.
  bool headstart_some(Headstart& h);
  // The head start's pairs as they were before it (a rebuild follows, which must carry
  // their springs over as the pass left them, and a failed one leaves the pass's forces).
  void undo_headstart(Headstart& h);
  template <class F> void for_each_saved(Headstart& h, F f);
  // The pairs [from, end) that force_pass computes in the first chunk of these shares
  // (early runs included).
  std::pair<long, long> first_chunk_pairs(Share share, Share pairs) const;
  // Before a team's steps: room in each thread's Headstart for its first chunk's pairs, up
  // to kHeadstartMostPairs (counted in memory_bytes()).
  void reserve_headstarts();
  std::size_t headstart_bytes() const;
  void forget_drift_bounds();  // the shares changed: each thread looks at its bodies again

  Model model_;
  Bodies bodies_;
  bool has_tracer_;
  int threads_;
  // The threads' shares: of the bodies (gather, kicks and drift; balanced on each thread's
  // busy time in the whole step) and of the pair forces, by first body (a thread's pairs
  // are a run of the list). The pair cuts follow the body cuts, except where a test fixes
  // them apart (fix_thread_shares).
  ThreadShares body_shares_, pair_shares_;
  // Per thread: its "early pairs", runs [first, second) of its pair share's pairs, in order,
  // that hold every pair with a body outside its body share (with the pairs between them
  // where runs lie close). A team thread computes them first in its pass and then says so
  // (pass_flags_): no other thread's gather or drift needs any other pair of it, and it
  // needs none of theirs but their early pairs. So a team's step has one barrier (the
  // rebuild vote) and each thread's pass goes chunk by chunk as a thread alone does.
  struct alignas(64) EarlyPairs {
    std::vector<std::pair<long, long>> runs;
    Share share{-1, -1}, pairs{-1, -1};  // the shares they were found for
    long list = -1;                      // and the list (list_serial_)
  };
  std::vector<EarlyPairs> early_pairs_;
  // Per thread: a head start on the next pass. A thread that reaches the vote's barrier
  // before the others computes, while it waits, the first pairs of its next pass's first
  // chunk (those that read only its own bodies, whose drift is done: not the early runs).
  // Its next pass then starts after them. The threads' busy times vary from step to step
  // by several microseconds (the lines that cross at the cuts), and a barrier makes every
  // step as long as its slowest thread's; the head start fills that wait with work. If the
  // vote asks for a rebuild, the pairs' springs, flags and forces are put back first
  // (undo_headstart), since the rebuild carries the springs into the new list. The bits are
  // the same: the same pairs are computed from the same state, only earlier.
  struct alignas(64) Headstart {
    std::uint64_t pass = 0;  // the pass they are for (0: none)
    long from = 0, until = 0, end = 0;  // pairs [from, until) done, less the early runs; up to end
    const std::vector<std::pair<long, long>>* early = nullptr;  // the early runs, skipped
    std::size_t run = 0;                                        // the first not below `until`
    // [from, until) as they were, for undo_headstart: sized outside the team
    // (reserve_headstarts), so that no step allocates; a head start stops where they end.
    std::vector<double> spring, fxy, ft;
    std::vector<std::uint8_t> touching;
    long pairs = 0, undone = 0;  // counts for headstart_counts()
  };
  static constexpr long kHeadstartPairs = 64;  // per call of headstart_some: about 0.2 us
  // Room for at most this many (about 6 us of pairs, 67 KB a thread): a thread that waits
  // at the vote computed 400-700 a step on average at 15k on two threads.
  static constexpr long kHeadstartMostPairs = 2048;
  std::vector<Headstart> headstarts_;
  std::vector<SampleScratch> sample_scratch_;
  std::vector<ContactList::SearchPart> search_parts_;  // a team rebuild's, per thread
  std::vector<std::exception_ptr> search_failures_;
  bool use_headstart_ = true;
  bool spins_stay_zero_ = false;  // at construction and restore, or set_spin_skipping
  bool spins_are_zero_for_good() const;
  long list_serial_ = 0;  // counts list rebuilds, for early_pairs()
  // Per thread: the number of the last pass whose early pairs it has done; one line each.
  std::vector<PassFlag> pass_flags_;
  std::uint64_t passes_ = 0;  // passes numbered so far (never reset: flags hold earlier numbers)
  // The barriers inside a step: TeamBarrier when the team has a CPU per thread (cpus_, the
  // CPUs this process may run on), OpenMP's when it has not (a spinning thread would hold a
  // CPU that the thread it waits for needs).
  TeamBarrier barrier_;
  int cpus_ = 1;
  bool load_balancing_ = true;
  long pass_chunk_ = kDefaultPassChunkBlocks * kSumBlock;
  PairKernel kernel_ = resolve_pair_kernel(PairKernel::automatic);
  long prefetch_pairs_from_ = kPrefetchPairsFrom;
  // The pair ring: on one thread, at kPairRingFrom bodies and more, the pair loop writes
  // pair k's force and f_t not to pair_fxy_ and pair_ft_ but to slot k & mask of a ring that
  // holds two pass chunks' pairs, so the gather finds them in cache and they never go to
  // DRAM and back (at 971k grains, 48 B per pair each step). The pairs whose force is read
  // past the next chunk (the seam's, some of the tracer's) are `runs`, computed first each
  // pass into slots of their own past the ring. The incidence's entries then hold slots,
  // not pair indices. A pass that ends an advance also copies every force to pair_fxy_ and
  // pair_ft_, which the observables read.
  struct PairRing {
    bool on = false;  // and then contacts_.incident holds slots
    long mask = 0;
    std::vector<std::pair<long, long>> runs;
    std::vector<long> run_slot;  // each run's first slot
    PageArray<double> fxy, ft;
  };
  PairRing ring_;
  long pair_ring_from_ = kPairRingFrom;
  long step_ = 0;
  ContactList contacts_;
  // Per block of kSumBlock bodies, and one more for the end: the index of its first body's
  // first pair (first_pair_of), found at each list build. At 971k grains each chunk's search
  // for it missed the cache at every probe: 1.5% of a step.
  std::vector<long> block_first_pair_;
  long step_now_ = 0, built_at_step_ = 0;  // the step of the rebuild under way, and of the last one
  // Per-pair force buffers (canonical pair order), gathered per body in a fixed order: x and
  // y side by side (pair k at 2k and 2k + 1), so that the gather loads both at once (one
  // thread, in one process: 8% off a step at 15k, 4% at 971k), and f_t.
  PageArray<double> pair_fxy_, pair_ft_;
  // Per-body wall springs.
  PageArray<double> wall_spring_bottom_, wall_spring_top_;
  // Per block of 64 bodies (whole blocks per thread and per chunk of a force pass): x-forces
  // of the walls and the plate, and the grains' momentum, so that these sums need no pass
  // of their own and come out the same for any thread count.
  std::vector<double> block_wall_fx_, block_plate_fx_, block_px_, block_py_;
  double grain_mass_ = 0.0;
  PageArray<std::uint8_t> wall_touching_;  // bits: bottom, top touching; bottom, top changed
  // One entry per distinct set of values, and each body's index into them.
  std::vector<KickFactors> kick_factors_;
  PageArray<std::uint32_t> kick_class_;
  std::vector<ExternalForce> external_;
  // Per thread: the contacts that changed in the steps of the last advance(), pairs (of its
  // pair share) and walls (of its body share), and where each step's end (the counts after
  // it). One line each at least.
  struct alignas(64) ChangeList {
    std::vector<ContactChange> pairs, walls;
    std::vector<std::size_t> pair_ends, wall_ends;
    void clear() { pairs.clear(); walls.clear(); pair_ends.clear(); wall_ends.clear(); }
    void end_step() { pair_ends.push_back(pairs.size()); wall_ends.push_back(walls.size()); }
  };
  std::vector<ChangeList> changes_;
  long listed_from_ = 0, listed_steps_ = 0;  // the steps the lists hold
  bool list_changes_ = false, in_step_lists_ = false;  // asked for; filled by the last advance()
  bool failed_step_ = false;  // a step threw part-way (its list rebuild failed)
  bool kick_pending_ = false;  // the last step left its second half-kick (StepEnd)
  // Per thread: a body of its share needs a rebuild (team_vote on OpenMP's barrier; its own
  // barrier carries the votes itself).
  std::vector<std::uint8_t> rebuild_votes_;
  // Per thread: a bound on how far its share's grains have moved since the list was built
  // (the sum of dt |v|max over the steps since it last looked); one cache line each.
  struct alignas(64) DriftBound {
    double distance = std::numeric_limits<double>::infinity();  // unknown: look
  };
  std::vector<DriftBound> drift_bounds_;
  // Written by the tracer's owner in every pass, so on a line of their own: drift_bounds_
  // just before them is read by every thread in every pass.
  alignas(64) double tracer_contact_x_ = 0.0;
  double tracer_contact_y_ = 0.0;
  // The tracer's state at the last sample step inside an advance (kept by the thread whose
  // share holds body 0, between the step's kicks), and the advance's samples so far.
  StepSample tracer_at_sample_;
  std::vector<StepSample> samples_;
  // The sums of a sample from the per-block arrays, in block order (no completeness check).
  ForceBalance summed_force_balance() const;
  void summed_grain_velocity(double& vx, double& vy) const;
  StepSample tracer_part() const;  // the tracer's fields of a sample, from the bodies as they are
  void finish_sample(StepSample& out, long step) const;  // the step, time and sums
  void record_sample(long step);  // from tracer_at_sample_ and the block sums, after a pass
  bool pair_forces_known_ = true;  // false from restore() to the first step (wall_contacts)
};

}  // namespace dragsim
