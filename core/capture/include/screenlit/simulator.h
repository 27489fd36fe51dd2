// SPDX-License-Identifier: MIT
// screenlit — a renderer of monitor-lit captures with known ground truth.
//
// Model (docs/simulator.md has the full description):
//  * orthographic camera looking down −z at the field of view of the config's camera;
//    one sample at each pixel centre;
//  * the scene is a height field z = h(x, y) (mm) with analytic normals: `sphere`
//    (a hemisphere on a plane), `relief` (a coin-like bas-relief), `stone` (a rough carved
//    slab), `step` (a slab split by a crack, one side lifted by up to 2.5 mm), `ball` (a whole
//    ball resting on dark cloth), `fossil` (a rough rock on dark cloth) or `coin` (a worn
//    bimetallic coin with scratches on dark cloth: two metals' coloured lobes); cast shadows come
//    from a horizon map of the height field;
//  * the cloth of `ball` and `fossil` is what real RTI photographs are shot on: black felt of
//    albedo ~0.014 whose fibres tilt each pixel's normal at random and scatter each light a
//    little differently (a factor no Lambertian model explains);
//  * materials: `matte` (Lambertian, BRDF ρ/π) or `glossy` (Lambertian plus a
//    normalised Blinn–Phong lobe ks·(e+8)/(8π)·(n·h)^e, white) on the object; the
//    table around it is always matte;
//  * each shot is the patch integrated as an area light (8×8 Gauss–Legendre samples per
//    patch, each with its own cast-shadow test, the exact polygon formula where a matte
//    point sees the whole patch), plus the monitors' black level over the whole screen
//    and an optional ambient term; the black frame is those last two alone;
//  * the camera gain is fixed by the capture's irradiance unit, so an unshadowed
//    matte pixel records ρ·(n·s) for the declared light s = intensity·direction;
//  * a camera: vignetting, a black level (an offset in every photo), read and shot noise,
//    8-bit quantisation of the linear values (JPEG is written by the command line);
//  * each monitor's white_rgb tints its light (a coloured white), and the config's
//    gray_card is a neutral matte card of known reflectance on the table.
// Ground truth "relit under direction l" is the image under a distant light of unit
// intensity: ρ·max(0, n·l)·V(l) for matte, plus π·f_spec·(n·l) for glossy.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "screenlit/image_io.h"
#include "screenlit/capture_plan.h"

namespace screenlit {

enum class SceneKind { Sphere, Relief, Stone, Step, Ball, Fossil, Coin };
enum class MaterialKind { Matte, Glossy };

SceneKind ParseSceneKind(const std::string& name);        ///< Error on unknown names
MaterialKind ParseMaterialKind(const std::string& name);

struct Material {
    MaterialKind kind = MaterialKind::Matte;
    double specular = 0.35;   ///< ks of the Blinn–Phong lobe (glossy only)
    double shininess = 60.0;  ///< exponent e
    double albedo_scale = 1.0;///< the object's diffuse albedo × this (0.05: a glossy black calibration sphere)
};

/// What the camera adds to the light the scene sends it, in this order: vignetting (the lens),
/// the black level, read and shot noise, clipping and 8-bit quantisation.
struct SimulateOptions {
    double noise_sigma = 0.0;  ///< read noise: Gaussian, linear units (1 = white)
    double shot_noise = 0.0;   ///< photon noise: variance per unit of signal (σ² = noise² + shot·I)
    double black_level = 0.0;  ///< an offset in every photo (a camera's black level), linear
    double flare = 0.0;        ///< veiling glare: this fraction of the photo's mean added to every pixel
    double vignetting = 0.0;   ///< the lens's fall-off: gain 1 − v·r², r = 1 at the image's corners
    double blur_px = 0.0;      ///< the lens's, demosaicing's and noise reduction's blur: a Gaussian of this σ (pixels), after the noise
    bool quantize8 = false;    ///< round linear values to multiples of 1/255, clamp to [0,1]
    double ambient = 0.0;      ///< ambient irradiance, in units of the capture's intensity
    uint64_t seed = 1;
};

/// A DSLR's JPEG photos of an RTI capture (docs/simulator.md, "The camera"; the figures of
/// real captures): read noise 0.0008, shot noise 2·10⁻⁵ per unit, black level 0.001, flare
/// 2 % of the photo's mean, vignetting 0.25. The command line writes them as quality-92 JPEG (`--camera dslr-jpeg`).
SimulateOptions DslrJpegCamera();

/// The height field of a scene on the camera's pixel grid, with its horizon map.
class Scene {
public:
    Scene(SceneKind kind, const CameraSpec& cam);
    int Width() const { return m_w; }
    int Height() const { return m_h; }
    Vec3 Position(int x, int y) const;
    Vec3 Normal(int x, int y) const { return m_normal[size_t(y) * m_w + x]; }
    /// Height (mm) above the object point's plane: z = 0 at the surface under the image centre.
    float HeightMm(int x, int y) const { return m_height[size_t(y) * m_w + x]; }
    const float* Albedo(int x, int y) const { return &m_albedo[(size_t(y) * m_w + x) * 3]; }
    /// True on the object, false on the (always matte) table or cloth around it.
    bool OnObject(int x, int y) const { return m_object[size_t(y) * m_w + x] == 1; }
    /// True on the dark cloth of the `ball` and `fossil` scenes.
    bool OnCloth(int x, int y) const { return m_object[size_t(y) * m_w + x] == 2; }
    /// False if the height field blocks direction `dir` from pixel (x, y).
    bool Visible(int x, int y, Vec3 dir) const;
    /// The highest horizon (tan of elevation) around pixel (x, y), over all azimuths:
    /// every direction steeper than this is visible.
    float MaxHorizon(int x, int y) const { return m_horizon_max[size_t(y) * m_w + x]; }
    /// Lays a neutral matte card of the given reflectance on the table (Error if the
    /// rectangle leaves the image or covers the object; `source` names the config).
    void PlaceGrayCard(const GrayCardSpec& card, const std::string& source);
    /// The glossy lobe at an object pixel: the scene's own (the `coin`'s metals: coloured, varying
    /// with wear) or else the material's white ks and exponent.
    void Lobe(int x, int y, const Material& m, double ks[3], double& e) const;
    /// Multiplies the object's albedo (not the table's) by k.
    void ScaleObjectAlbedo(double k);

private:
    CameraSpec m_cam;
    int m_w, m_h;
    double m_pixel_mm;
    std::vector<float> m_height, m_albedo, m_horizon, m_horizon_max;  // horizon: tan of the elevation, per azimuth bin
    std::vector<Vec3> m_normal;
    std::vector<float> m_spec;      // the scene's own lobe per pixel (ks R, G, B, exponent), empty if none
    std::vector<uint8_t> m_object;  // 0 table, 1 object, 2 cloth
    static constexpr int kAzimuths = 48;
    void BuildHorizon();
};

class Simulator {
public:
    Simulator(const CapturePlan& plan, SceneKind scene, Material material, SimulateOptions opt);
    ~Simulator();

    const Scene& GetScene() const { return *m_scene; }
    /// The photo of shot `i` of the plan (linear RGB).
    Image RenderShot(size_t i) const;
    /// The black frame: monitors at black level plus ambient.
    Image RenderBlack() const;
    /// Ground truth under a distant light of direction `l` and unit intensity.
    Image RenderDistant(Vec3 l) const;
    /// A photo under a distant light of direction `l` and relative intensity `intensity`, as the
    /// camera records it (the options' vignetting, black level, noise; `stream` seeds the noise).
    Image RenderDistantPhoto(Vec3 l, double intensity, uint64_t stream) const;
    Image NormalMap() const;   ///< RGB = unit normal XYZ
    Image AlbedoMap() const;   ///< Lambertian albedo ρ (RGB)
    Image HeightMap() const;   ///< one channel: the height field (mm), as Scene::HeightMm

private:
    struct Emitter {
        Quad quad;
        double radiance;
        double profile_exponent;
        double rgb[3];  ///< the monitor's white as the camera records it
    };
    void Shade(const std::vector<Emitter>& emitters, Image& img) const;
    void ApplyCamera(Image& img, uint64_t stream) const;

    const CapturePlan& m_plan;
    std::unique_ptr<Scene> m_scene;
    Material m_material;
    SimulateOptions m_opt;
    std::vector<Emitter> m_black_emitters;
};

}  // namespace screenlit

// ---------------------------------------------------------------------------------------
// A highlight-RTI rig (docs/simulator.md): lights nobody measured, glossy spheres in the
// frame. A table (the plane z = 0, matte, faintly textured, with an optional white label)
// seen by an orthographic or a pinhole camera looking straight down from distance_mm;
// spheres resting on the table, glossy black (diffuse 0.03 plus a sharp normalised
// Blinn–Phong lobe) or chrome (a mirror of the light's disc, a static lamp and a dim room);
// a distant or a point light (isotropic, 1/d²); cast shadows of the spheres on the table;
// 4×4 samples per pixel on the spheres; noise, clipping at 1 and 8-bit quantisation like a
// camera. Light vectors and positions use the object frame: x right, y up, z towards the
// camera, the origin on the table under the image centre.
namespace screenlit {

enum class BallKind { Black, Chrome };

struct DomeBall {
    double x_mm = 0, y_mm = 0, radius_mm = 12.5;  ///< resting on the table: centre at z = radius
    BallKind kind = BallKind::Black;
    double shininess = 500.0;                    ///< black: the lobe's exponent
    /// A polished metal ring the ball sits in (a mount): a torus lying on the table around the
    /// ball, its tube from 1.15 to 1.95 ball radii out (major radius 1.55 R, minor 0.4 R), an
    /// 80 % mirror like chrome: it mirrors the lit light too (a second highlight beside the ball's).
    bool mount = false;
};

struct DomeCamera {
    int width_px = 640, height_px = 480;
    double distance_mm = 600.0;     ///< camera height above the table
    double focal_mm = 0.0;          ///< 0 = orthographic
    double sensor_mm = 36.0;        ///< sensor width (perspective)
    double field_width_mm = 200.0;  ///< orthographic: the table width seen
    bool Perspective() const { return focal_mm > 0.0; }
    /// The table width the image spans (perspective: at the table).
    double TableWidthMm() const { return Perspective() ? sensor_mm * distance_mm / focal_mm : field_width_mm; }
};

struct DomeLight {
    Vec3 vec{0, 0, 1};          ///< distant: direction; point: position (mm)
    bool point = false;
    double intensity = 1.0;     ///< irradiance (normal incidence) it gives at the origin
};

struct DomeScene {
    DomeCamera camera;
    std::vector<DomeBall> balls;
    bool label = false;                ///< a white matte card on the table
    double label_mm[4] = {0, 0, 0, 0}; ///< x, y (centre), w, h
    bool lamp = true;                  ///< a static bright lamp the chrome mirrors in every photo
    Vec3 lamp_direction{0.35, 0.55, 0.76};
    double source_deg = 1.0;           ///< the light's angular radius as the chrome sees it (distant)
    double source_mm = 10.0;           ///< the light's radius (point lights)
    double gain = 1.0;                 ///< exposure: values above 1 clip
    /// The dome's unlit LEDs: the mirrors (chrome, mounts) and the glossy black balls see every
    /// light of the rig that is not lit in the photo as a dim static source of this radiance
    /// (0 = none; the room is 0.03), the faint grid of dots a real dome leaves on its balls.
    double unlit_led = 0.0;
    /// Lens vignetting: the image is multiplied by 1 − vignetting·(r/r_corner)².
    double vignetting = 0.0;
    double noise_sigma = 0.0;
    bool quantize8 = false;
    uint64_t seed = 1;
    std::vector<DomeLight> lights;
};

/// Reads a rig description (docs/simulator.md, "highlight RTI"): camera, spheres, label,
/// lights (explicit, or generated: count, zenith range, distance). Error naming the file.
DomeScene LoadDomeScene(const std::string& path);
/// The photo under `light` (linear RGB, clipped to [0, 1]); `stream` seeds its noise.
Image RenderDome(const DomeScene& scene, const DomeLight& light, uint64_t stream);
/// The light's direction seen from a point of the object frame.
Vec3 DomeLightDirection(const DomeLight& light, Vec3 point_mm);

}  // namespace screenlit
