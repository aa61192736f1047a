#include "support/test_support.h"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace psm::test {

std::filesystem::path write_file(const std::filesystem::path& file, const std::string& bytes) {
  std::filesystem::remove(file);
  std::ofstream o(file, std::ios::binary | std::ios::trunc);
  o.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!o.good()) throw std::runtime_error("cannot write " + file.string());
  return file;
}

std::map<std::string, std::filesystem::file_time_type> file_times(const std::filesystem::path& dir) {
  std::map<std::string, std::filesystem::file_time_type> t;
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir))
    if (e.is_regular_file()) t[std::filesystem::relative(e.path(), dir).generic_string()] = e.last_write_time();
  return t;
}

std::string shell_quote(const std::filesystem::path& p) {
  std::string q(1, '\'');  // built by append: GCC 12 warns falsely (-Wrestrict) on "'" + std::string
  q.append(p.string()).push_back('\'');
  return q;
}

double signed_volume(const std::vector<Vec3>& vertices, const std::vector<std::array<std::int32_t, 3>>& triangles) {
  double v = 0;
  for (const auto& t : triangles)
    v += dot(vertices[static_cast<std::size_t>(t[0])],
             cross(vertices[static_cast<std::size_t>(t[1])], vertices[static_cast<std::size_t>(t[2])])) /
         6.0;
  return v;
}

std::int64_t count_set(const Mask& mask) {
  std::int64_t n = 0;
  for (auto v : mask.voxels) n += v != 0;
  return n;
}

Volume affine_intensities(const Volume& volume, double scale, double offset) {
  Volume out = volume;
  for (float& v : out.voxels) v = static_cast<float>(scale * static_cast<double>(v) + offset);
  return out;
}

Mat3 rotation(Vec3 axis, double angle_rad) {
  const Vec3 u = (1.0 / norm(axis)) * axis;
  const double c = std::cos(angle_rad), s = std::sin(angle_rad), t = 1.0 - c;
  return {{{t * u[0] * u[0] + c, t * u[0] * u[1] - s * u[2], t * u[0] * u[2] + s * u[1]},
           {t * u[0] * u[1] + s * u[2], t * u[1] * u[1] + c, t * u[1] * u[2] - s * u[0]},
           {t * u[0] * u[2] - s * u[1], t * u[1] * u[2] + s * u[0], t * u[2] * u[2] + c}}};
}

std::filesystem::path fresh_dir(const std::string& name) {
  const std::filesystem::path dir = std::filesystem::path(PSMESH_TEST_TMP) / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

int spawn_cli(const std::vector<std::string>& args, const std::filesystem::path& out_file,
              const std::filesystem::path& err_file) {
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    const int out = ::open(out_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = ::open(err_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int in = ::open("/dev/null", O_RDONLY);
    ::dup2(out, 1);
    ::dup2(err, 2);
    ::dup2(in, 0);
    std::vector<char*> argv;
    std::string exe = PSMESH_CLI_PATH;
    argv.push_back(exe.data());
    std::vector<std::string> copy = args;
    for (auto& a : copy) argv.push_back(a.data());
    argv.push_back(nullptr);
    ::execv(exe.c_str(), argv.data());
    ::_exit(127);
  }
  return pid;
}

CliResult run_cli(const std::vector<std::string>& args) {
  const auto dir = std::filesystem::path(PSMESH_TEST_TMP) / "cli-capture";
  std::filesystem::create_directories(dir);
  const std::string tag = std::to_string(::getpid()) + "-" + std::to_string(std::rand());
  const auto out_file = dir / ("out-" + tag), err_file = dir / ("err-" + tag);
  const pid_t pid = spawn_cli(args, out_file, err_file);
  int status = 0;
  ::waitpid(pid, &status, 0);
  CliResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.out = read_file(out_file);
  r.err = read_file(err_file);
  std::filesystem::remove(out_file);
  std::filesystem::remove(err_file);
  return r;
}

std::pair<int, std::string> run_shell(const std::string& cmd) {
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return {-1, ""};
  std::string out;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  const int st = ::pclose(p);
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, out};
}

std::string read_file(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

SurfaceMesh box(const Vec3& lo, const Vec3& hi, int n, const std::string& organ) {
  SurfaceMesh m;
  m.organ = organ;
  std::map<std::array<int, 3>, int> id;
  const auto vertex = [&](std::array<int, 3> ijk) {
    const auto it = id.find(ijk);
    if (it != id.end()) return it->second;
    Vec3 p;
    for (int a = 0; a < 3; ++a) p[a] = lo[a] + (hi[a] - lo[a]) * ijk[a] / n;
    m.vertices_lps_mm.push_back(p);
    return id[ijk] = static_cast<int>(m.vertices_lps_mm.size()) - 1;
  };
  for (int a = 0; a < 3; ++a)
    for (int side = 0; side <= n; side += n) {
      const int b = (a + 1) % 3, c = (a + 2) % 3;  // e_b x e_c = e_a
      for (int u = 0; u < n; ++u)
        for (int v = 0; v < n; ++v) {
          std::array<int, 3> q[4];
          const int uv[4][2] = {{u, v}, {u + 1, v}, {u + 1, v + 1}, {u, v + 1}};
          for (int k = 0; k < 4; ++k) {
            q[k][a] = side;
            q[k][b] = uv[k][0];
            q[k][c] = uv[k][1];
          }
          int w[4];
          for (int k = 0; k < 4; ++k) w[k] = vertex(q[k]);
          if (side == n) {
            m.triangles.push_back({w[0], w[1], w[2]});
            m.triangles.push_back({w[0], w[2], w[3]});
          } else {
            m.triangles.push_back({w[0], w[2], w[1]});
            m.triangles.push_back({w[0], w[3], w[2]});
          }
        }
    }
  return m;
}

}  // namespace psm::test
