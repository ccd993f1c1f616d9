#pragma once
// Every subcommand: int cmd(argc, argv), argv[0] = "iic <name>".
namespace iic {
class Config;
}

namespace iic::cli {

int cmd_resolution(int argc, char** argv);
int cmd_map_points(int argc, char** argv);
int cmd_predict(int argc, char** argv);
int cmd_rectify(int argc, char** argv);
int cmd_simulate(int argc, char** argv);
int cmd_autocorr(int argc, char** argv);
int cmd_condition(int argc, char** argv);
int cmd_reconstruct(int argc, char** argv);
int cmd_compare_losses(int argc, char** argv);
int cmd_metrics(int argc, char** argv);
int cmd_ssim(int argc, char** argv);
int cmd_net(int argc, char** argv);
int cmd_run(int argc, char** argv);
int cmd_config(int argc, char** argv);
int cmd_batch(int argc, char** argv);

// What `iic run --check` reads (every key, every value that needs no data,
// the input files there); throws InputError. Also `iic batch --dry-run`'s check.
void check_run_config(const Config& cfg);

}  // namespace iic::cli
