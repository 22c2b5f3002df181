// One thread at a time per simulator object (lsmarm._kernel.LsmTrial, SpinCore): a call that finds the
// object busy in another thread's call, or a step of a trial another thread has reset since, raises
// RuntimeError instead of racing on the object's state. Separate objects share nothing mutable and run
// in parallel (the batch calls make their own trials).
#pragma once

#include <atomic>
#include <stdexcept>
#include <string>
#include <thread>

namespace lsm {

struct ThreadGuard {
    std::atomic<bool> busy{false};
    std::thread::id owner;  // the thread that last reset the object (its trial's thread)

    static std::string advice() {
        return "; a simulator object serves one thread at a time: make one per thread (separate objects run in "
               "parallel)";
    }
    // the caller must be the thread that reset the object
    void check_owner(const char *what) const {
        if (owner != std::this_thread::get_id())
            throw std::runtime_error(std::string(what) + ": its trial was started (reset) by another thread" + advice());
    }
};

// marks the guard busy for the scope of one call
class GuardedCall {
   public:
    GuardedCall(ThreadGuard &g, const char *what) : g_(g) {
        if (g_.busy.exchange(true, std::memory_order_acquire))
            throw std::runtime_error(std::string(what) + " is in use by a call in another thread" + ThreadGuard::advice());
    }
    ~GuardedCall() { g_.busy.store(false, std::memory_order_release); }
    GuardedCall(const GuardedCall &) = delete;
    GuardedCall &operator=(const GuardedCall &) = delete;

   private:
    ThreadGuard &g_;
};

}  // namespace lsm
