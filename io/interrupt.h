#pragma once
// Ctrl-C handling for long runs: the first SIGINT sets a flag that solvers
// poll between iterations, so they stop cleanly and write their best result;
// a second SIGINT terminates at once.
#include <signal.h>

namespace iic {

void install_interrupt_handler();
// SIGTERM (what Slurm sends on scancel, requeue and time-out) as a clean stop
// too: for `iic batch`, which then passes it on to the item running and
// releases its claim.
void install_termination_handler();
bool terminated();  // the stop came from SIGTERM
bool interrupted();
void clear_interrupt();   // for tests
void request_interrupt(); // for tests and callers that want a clean stop

// For a host with its own SIGINT handling (the Python module, a notebook's
// kernel): while it lives, a SIGINT sets the flag above (every SIGINT: a
// second one does not end the host's process) and the flag starts clear;
// the host's handler is put back when it goes.
class ScopedInterruptHandler {
 public:
  ScopedInterruptHandler();
  ~ScopedInterruptHandler();
  ScopedInterruptHandler(const ScopedInterruptHandler&) = delete;
  ScopedInterruptHandler& operator=(const ScopedInterruptHandler&) = delete;

 private:
  struct sigaction previous_;  // the host's, exactly as it was (flags included)
};

}  // namespace iic
