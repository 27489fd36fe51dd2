// SPDX-License-Identifier: MIT
// screenlit — a shoot driven from outside (the web capture page, or a tethered camera):
// the plan's patterns in turn, each photo handed in, validated and stored atomically under
// the name the plan gives it, then the fit. Resumable (photos already stored count), and a
// finished shoot is never overwritten. Plain shoots are one plan in DIR; adaptive shoots run
// the adaptive loop (adapt.h) with its capture-folder source, round by round in DIR/round_K.
// No HTTP here: `screenlit capture` puts a server in front of it.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "screenlit/adapt.h"
#include "screenlit/capture_config.h"
#include "screenlit/fit.h"
#include "screenlit/image_io.h"
#include "screenlit/light_set.h"
#include "screenlit/vec3.h"

namespace screenlit {

enum class ShootState { Waiting, Capturing, Fitting, Done, Error };
const char* ShootStateName(ShootState s);

struct ShootOptions {
    bool adaptive = false;
    AdaptOptions adapt;             ///< adaptive shoots (decode/encoding are taken from `fit`)
    FitOptions fit;                 ///< plain shoots' fit (decode: see make_decode)
    std::string photo_extension = "png";  ///< what arrives: png from the browser, the camera's own otherwise
    size_t max_upload_bytes = size_t(64) << 20;
    /// The photos' decode once the manifest exists (the capture's calibration, from the
    /// CLI's OCIO glue); may return null.
    std::function<std::shared_ptr<const PixelDecode>(const LightSet&)> make_decode;
};

/// One photo to take: its pattern (a file under the round's folder), its name, its exposure.
struct ShootItem {
    int index = 0;               ///< 0..n-1 in the order to shoot (the black frame first)
    std::string label;           ///< "black frame", "shot 3 of 24"
    std::string file;            ///< relative to the round folder, e.g. images/003.png
    std::string pattern;         ///< relative to the round folder, e.g. patterns/003.png
    double exposure = 1.0;
    double intensity = 0.0;      ///< the patch's relative brightness (0 for the black frame)
    bool done = false;
};

struct ShootStatus {
    ShootState state = ShootState::Waiting;
    int captured = 0, total = 0, round = 1;
    std::string message;
};

class Shoot {
public:
    /// Creates DIR (plan, patterns, capture.json) or resumes it. Errors: a finished shoot
    /// (DIR/result.rexr exists), a folder started with another configuration, a config
    /// with more than one monitor (a web page drives one screen).
    Shoot(const CaptureConfig& cfg, std::string dir, ShootOptions opt);
    ~Shoot();

    ShootStatus Status() const;
    std::vector<ShootItem> Items() const;       ///< the current round's photos
    std::string RoundDir() const;                ///< absolute
    std::string PatternPath(int index) const;    ///< absolute; Error for an unknown index
    std::string ResultPath() const { return m_dir + "/result.rexr"; }
    const CaptureConfig& Config() const { return m_cfg; }

    /// Stores photo `index` from the bytes of an image file (the browser's PNG): checks
    /// the size limit and that it decodes, to the same size as the photos already stored,
    /// writes it as an 8-bit RGB file under the plan's name (temporary name, renamed).
    /// Retakes are allowed until the shoot is fitted. Throws Error with the reason.
    void StoreBytes(int index, const std::string& bytes);
    /// The same from a file a camera command produced (moved into place when valid).
    void StoreFile(int index, const std::string& path);
    /// The absolute path a camera command should write photo `index` to (a temporary).
    std::string CameraTarget(int index) const;

    /// Every photo in: fit (plain), or run the adaptive loop one round further (which may
    /// ask for another round: the state goes back to Capturing with new items). Blocking;
    /// the server calls it on a worker thread. Errors are kept in the status, not thrown.
    void Finish();
    /// Something the page reports (camera denied, tab hidden): kept as the status message.
    void Note(const std::string& message);

    /// The fitted result relit under `l`, as an sRGB 8-bit PNG file's bytes.
    std::string RelitPng(Vec3 l) const;

private:
    void LoadItems();                 // from the round's capture.json (lock held)
    Image CheckPhoto(int index, const std::string& path);  // decoded, or Error (lock held)
    void Recount();                   // captured/state after a photo is stored (lock held)

    CaptureConfig m_cfg;
    std::string m_dir;
    ShootOptions m_opt;
    mutable std::mutex m_mu;
    ShootStatus m_status;
    std::string m_round_dir;
    std::vector<ShootItem> m_items;
    int m_photo_w = 0, m_photo_h = 0;         // the size of the photos stored so far
    std::unique_ptr<CaptureSource> m_source;  // adaptive: the capture-folder source
};

}  // namespace screenlit
