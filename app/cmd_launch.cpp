// yk6d launch --nproc N -- train ARGS...: N local data-parallel ranks, as torchrun --standalone: each a yk6d
// process with RANK, LOCAL_RANK, WORLD_SIZE, MASTER_ADDR and MASTER_PORT set, the cores split between them.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "commands.hpp"
#include "yk6d/core/result.hpp"

namespace yk6d::app {

namespace {

// A free TCP port on the loopback (the kernel's choice), for the rendezvous.
int freePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) throw Failure(std::string("launch: cannot open a socket: ") + std::strerror(errno));
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof a;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 || ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    ::close(fd);
    throw Failure(std::string("launch: cannot find a free port: ") + std::strerror(errno));
  }
  ::close(fd);
  return ntohs(a.sin_port);
}

volatile std::sig_atomic_t g_signal = 0;
void onSignal(int s) { g_signal = s; }

std::string describe(int status) {
  if (WIFSIGNALED(status)) return std::string("was killed by signal ") + std::to_string(WTERMSIG(status)) + " (" + strsignal(WTERMSIG(status)) + ")";
  return "exited with code " + std::to_string(WEXITSTATUS(status));
}

}  // namespace

void registerLaunch(CLI::App& app) {
  auto* cmd = app.add_subcommand("launch",
                                 "Start N local data-parallel ranks of a yk6d command (yk6d launch --nproc 2 -- train --config C): "
                                 "each gets RANK, LOCAL_RANK, WORLD_SIZE, MASTER_ADDR, MASTER_PORT and cores / N threads");
  struct Opts {
    int nproc = 2, port = 0;
    std::vector<std::string> args;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--nproc", o->nproc, "Ranks to start on this machine")->capture_default_str()->check(CLI::Range(1, 256));
  cmd->add_option("--master-port", o->port, "Rendezvous port on 127.0.0.1 (0 = a free one)")->capture_default_str()->check(CLI::Range(0, 65535));
  cmd->add_option("command", o->args, "The yk6d command and its arguments, after --")->required()->expected(-1);
  cmd->callback([o]() {
    if (o->args.front() != "train")
      throw Failure("launch: only 'train' runs data-parallel (got '" + clipped(o->args.front(), 40) + "')");
    bool has_threads = false;
    for (const auto& a : o->args) has_threads = has_threads || a.rfind("threads=", 0) == 0;
    const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
    const int threads = std::max(1, static_cast<int>(cores) / o->nproc);
    const int port = o->port > 0 ? o->port : freePort();
    std::fprintf(stderr, "launch: %d ranks on 127.0.0.1:%d, %d LibTorch thread(s) each%s\n", o->nproc, port, threads,
                 has_threads ? " (threads= given: kept)" : "");
    std::vector<std::string> argv_s = {"/proc/self/exe"};
    argv_s.insert(argv_s.end(), o->args.begin(), o->args.end());
    if (!has_threads) argv_s.push_back("threads=" + std::to_string(threads));
    std::vector<char*> argv;
    for (auto& a : argv_s) argv.push_back(a.data());
    argv.push_back(nullptr);

    std::signal(SIGINT, onSignal);
    std::signal(SIGTERM, onSignal);
    std::vector<pid_t> pids(static_cast<size_t>(o->nproc), -1);
    for (int r = 0; r < o->nproc; ++r) {
      const pid_t pid = ::fork();
      if (pid < 0) throw Failure(std::string("launch: fork failed: ") + std::strerror(errno));
      if (pid == 0) {
        ::setenv("RANK", std::to_string(r).c_str(), 1);
        ::setenv("LOCAL_RANK", std::to_string(r).c_str(), 1);
        ::setenv("WORLD_SIZE", std::to_string(o->nproc).c_str(), 1);
        ::setenv("MASTER_ADDR", "127.0.0.1", 1);
        ::setenv("MASTER_PORT", std::to_string(port).c_str(), 1);
        ::execv(argv[0], argv.data());
        std::fprintf(stderr, "error: launch: rank %d: cannot run %s: %s\n", r, argv[0], std::strerror(errno));
        ::_exit(127);
      }
      pids[static_cast<size_t>(r)] = pid;
    }
    // Wait for all; the first rank to fail ends the others (they would fail at their next collective anyway).
    int running = o->nproc, first_failed = -1, first_status = 0;
    bool stopping = false;
    auto stopAll = [&](int sig) {
      for (pid_t p : pids)
        if (p > 0) ::kill(p, sig);
    };
    auto deadline = std::chrono::steady_clock::time_point::max(), grace = deadline;
    while (running > 0) {
      int status = 0;
      const pid_t p = ::waitpid(-1, &status, WNOHANG);
      if (p > 0) {
        for (int r = 0; r < o->nproc; ++r)
          if (pids[static_cast<size_t>(r)] == p) {
            pids[static_cast<size_t>(r)] = -1;
            --running;
            const bool ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
            if (!ok && first_failed < 0) {
              first_failed = r;
              first_status = status;
            }
          }
        continue;
      }
      // After a failure the others get 10 s to notice (a lost peer ends their collective at once) and say so
      // themselves; then SIGTERM, and SIGKILL 20 s later. Ctrl-C stops them at once.
      if (first_failed >= 0 && grace == std::chrono::steady_clock::time_point::max())
        grace = std::chrono::steady_clock::now() + std::chrono::seconds(10);
      if (!stopping && (g_signal || std::chrono::steady_clock::now() > grace)) {
        stopping = true;
        stopAll(SIGTERM);
        deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
      }
      if (stopping && std::chrono::steady_clock::now() > deadline) {
        stopAll(SIGKILL);
        deadline = std::chrono::steady_clock::time_point::max();
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    if (g_signal && first_failed < 0) throw ExitCode{128 + static_cast<int>(g_signal)};
    if (first_failed >= 0) {
      std::fprintf(stderr, "error: launch: rank %d %s; the other ranks were stopped\n", first_failed, describe(first_status).c_str());
      throw ExitCode{WIFEXITED(first_status) ? WEXITSTATUS(first_status) : 1};
    }
  });
}

}  // namespace yk6d::app
