// The request loop of the compiled Verilator benches (sim/verilator_main.cpp, sim/axi_main.cpp):
// connect to the Unix socket of the host's sim/link.py SimulatorLink, then answer every request
// line with exactly one line, in order, until `quit` or until the host closes the connection.
// What a request means is the bench's: serve() hands each line to its handler.
//
// The host may write several requests at once and counts newlines to collect their answers, so
// a line is read whole however long it is (an AXI token packet in hex is long), every answer
// is one line, and each is flushed as soon as it is made (the host may be waiting on it before
// it writes more). A host that goes away ends the loop at the end of its input; an unterminated
// last line is what it was writing when it went, and is not served.
//
// Quoted includes search the including file's folder first, and Verilator compiles a main by
// its own path: the benches find this header next to them with no -I (sim/compiled.py hashes
// every header there into the build's cache key).

#ifndef SPINAL_SIM_SOCKET_LOOP_H
#define SPINAL_SIM_SOCKET_LOOP_H

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

class SocketLoop {
public:
    SocketLoop() = default;
    SocketLoop(const SocketLoop&) = delete;
    SocketLoop& operator=(const SocketLoop&) = delete;

    ~SocketLoop() {
        if (in_) std::fclose(in_);
        if (out_) std::fclose(out_);
    }

    // Connect to the socket at `path`; false, the reason written to stderr as the bench's last
    // error line (sim/compiled.Process.last_error), when that fails.
    bool connect(const char* path) {
        const int fd = socket(AF_UNIX, SOCK_STREAM, 0);
        if (fd < 0) return fail("cannot connect to", path);
        sockaddr_un addr{};
        addr.sun_family = AF_UNIX;
        std::strncpy(addr.sun_path, path, sizeof(addr.sun_path) - 1);
        if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
            const int err = errno;
            close(fd);
            errno = err;
            return fail("cannot connect to", path);
        }
        // Separate streams for the two directions: one FILE read and written both ways would
        // need a seek between a read and a write.
        in_ = fdopen(fd, "r");
        if (!in_) {
            const int err = errno;
            close(fd);
            errno = err;
            return fail("cannot read the connection to", path);
        }
        const int out_fd = dup(fd);
        out_ = out_fd < 0 ? nullptr : fdopen(out_fd, "w");
        if (!out_) {
            const int err = errno;
            if (out_fd >= 0) close(out_fd);
            errno = err;
            return fail("cannot write the connection to", path);
        }
        return true;
    }

    // Answer each request line (given without its newline) with `handler(line)`, a
    // std::string of one line (without its newline), until `quit` (its first word) or the end
    // of the host's input. Call after a successful connect().
    template <typename Handler>
    void serve(Handler&& handler) {
        std::string line;
        while (read_line(line)) {
            char verb[16] = {0};
            std::sscanf(line.c_str(), "%15s", verb);
            if (std::strcmp(verb, "quit") == 0) return;
            std::string answer = handler(static_cast<const std::string&>(line));
            answer += '\n';
            std::fputs(answer.c_str(), out_);
            std::fflush(out_);
        }
    }

private:
    static bool fail(const char* what, const char* path) {
        std::fprintf(stderr, "error: %s %s: %s\n", what, path, std::strerror(errno));
        return false;
    }

    // The next whole line into `line`, its newline dropped; false at the end of the input.
    bool read_line(std::string& line) {
        line.clear();
        while (std::fgets(buf_.data(), static_cast<int>(buf_.size()), in_)) {
            line += buf_.data();
            if (!line.empty() && line.back() == '\n') {
                line.pop_back();
                return true;
            }
        }
        return false;
    }

    FILE* in_ = nullptr;
    FILE* out_ = nullptr;
    std::vector<char> buf_ = std::vector<char>(1 << 16);
};

#endif  // SPINAL_SIM_SOCKET_LOOP_H
