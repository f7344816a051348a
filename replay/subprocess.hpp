// Starting other programs (the plotting scripts, a sweep's runs) without a shell, so that
// paths are never interpreted. Their output is discarded.
#pragma once
#include <sys/types.h>

#include <string>
#include <vector>

namespace dragsim {

// Runs a program with these arguments and waits; returns its exit status, or -1 when it
// could not start or did not exit normally.
int run_program(const std::vector<std::string>& argv);
// The same without waiting: the child's pid, or -1 when it could not start.
pid_t spawn_program(const std::vector<std::string>& argv);

// Draws a plot with Debian's python3 and one of tools/*.py (`script` is its file name);
// prints a note naming what is missing when it cannot, never fails the command.
void draw_plot(const std::string& script, const std::vector<std::string>& args);

}  // namespace dragsim
