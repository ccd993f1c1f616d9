#include "io/interrupt.h"

#include <csignal>
#include <cstdlib>

namespace iic {
namespace {
volatile std::sig_atomic_t g_interrupted = 0;

volatile std::sig_atomic_t g_terminated = 0;

extern "C" void on_sigint(int) {
  if (g_interrupted) std::_Exit(130);
  g_interrupted = 1;
}

extern "C" void on_sigterm(int) {
  if (g_interrupted) std::_Exit(143);
  g_terminated = 1;
  g_interrupted = 1;
}
extern "C" void on_sigint_hosted(int) { g_interrupted = 1; }
}  // namespace

ScopedInterruptHandler::ScopedInterruptHandler() {
  clear_interrupt();
  struct sigaction ours {};
  ours.sa_handler = on_sigint_hosted;
  sigemptyset(&ours.sa_mask);
  sigaction(SIGINT, &ours, &previous_);
}

ScopedInterruptHandler::~ScopedInterruptHandler() { sigaction(SIGINT, &previous_, nullptr); }

void install_interrupt_handler() { std::signal(SIGINT, on_sigint); }
void install_termination_handler() { std::signal(SIGTERM, on_sigterm); }
bool interrupted() { return g_interrupted != 0; }
bool terminated() { return g_terminated != 0; }
void clear_interrupt() { g_interrupted = 0, g_terminated = 0; }
void request_interrupt() { g_interrupted = 1; }

}  // namespace iic
