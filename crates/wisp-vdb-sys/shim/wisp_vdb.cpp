// wisp_vdb.cpp - the only C++ translation unit of wisp-vdb-sys.
//
// Kept to one file because the OpenVDB points headers are expensive to
// compile (~25 s per unit here); build.rs always builds it optimised.
// Every extern "C" entry point funnels through `guarded`, so no C++
// exception ever unwinds into Rust.

#include "wisp_vdb.h"

#include <openvdb/openvdb.h>
#include <openvdb/io/File.h>
#include <openvdb/points/PointConversion.h>
#include <openvdb/points/PointDataGrid.h>
#include <openvdb/tools/PointIndexGrid.h>

#include <cstdio>
#include <cstring>
#include <exception>
#include <memory>
#include <new>
#include <string>
#include <type_traits>
#include <vector>

namespace {

// A caller error detected by the shim itself (as opposed to one from OpenVDB).
struct InvalidArgument : std::exception {
    explicit InvalidArgument(std::string m) : msg(std::move(m)) {}
    const char *what() const noexcept override { return msg.c_str(); }
    std::string msg;
};

void set_error(char *err, size_t err_len, const char *msg) {
    if (err != nullptr && err_len > 0) {
        std::snprintf(err, err_len, "%s", msg);
    }
}

template <typename F>
int guarded(char *err, size_t err_len, F &&body) {
    try {
        openvdb::initialize();
        body();
        set_error(err, err_len, "");
        return WISP_VDB_OK;
    } catch (const InvalidArgument &e) {
        set_error(err, err_len, e.what());
        return WISP_VDB_ERR_INVALID;
    } catch (const openvdb::IoError &e) {
        set_error(err, err_len, e.what());
        return WISP_VDB_ERR_IO;
    } catch (const openvdb::Exception &e) {
        set_error(err, err_len, e.what());
        return WISP_VDB_ERR_OPENVDB;
    } catch (const std::bad_alloc &) {
        set_error(err, err_len, "out of memory");
        return WISP_VDB_ERR_ALLOC;
    } catch (const std::exception &e) {
        set_error(err, err_len, e.what());
        return WISP_VDB_ERR_OTHER;
    } catch (...) {
        set_error(err, err_len, "unknown C++ exception");
        return WISP_VDB_ERR_OTHER;
    }
}

std::string required_name(const char *name, const char *what) {
    if (name == nullptr || name[0] == '\0') {
        throw InvalidArgument(std::string(what) + " must be a non-empty string");
    }
    return std::string(name);
}

std::vector<openvdb::Vec3f> to_vec3(const float *xyz, size_t n) {
    std::vector<openvdb::Vec3f> out(n);
    for (size_t i = 0; i < n; ++i) {
        out[i] = openvdb::Vec3f(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
    }
    return out;
}

// Houdini's `orient`: math::Quat<float> ("quats"), whose four components are
// x y z w (the real part last), exactly the order wisp hands over.
std::vector<openvdb::math::Quats> to_quats(const float *xyzw, size_t n) {
    std::vector<openvdb::math::Quats> out(n);
    for (size_t i = 0; i < n; ++i) {
        out[i] = openvdb::math::Quats(xyzw[4 * i], xyzw[4 * i + 1], xyzw[4 * i + 2],
                                      xyzw[4 * i + 3]);
    }
    return out;
}

// Appends an uncompressed attribute and fills it in point-index order.
template <typename T>
void add_attribute(openvdb::points::PointDataGrid &grid,
                   const openvdb::tools::PointIndexGrid &index, const char *name,
                   const std::vector<T> &values) {
    openvdb::points::appendAttribute<T, openvdb::points::NullCodec>(grid.tree(), name);
    openvdb::points::PointAttributeVector<T> wrapper(values);
    openvdb::points::populateAttribute<openvdb::points::PointDataTree,
                                       openvdb::tools::PointIndexTree,
                                       openvdb::points::PointAttributeVector<T>>(
        grid.tree(), index.tree(), name, wrapper);
}

void write_grid(const char *path, openvdb::GridBase::Ptr grid) {
    openvdb::io::File file(required_name(path, "path"));
    openvdb::GridPtrVec grids{grid};
    file.write(grids);
    file.close();
}

// Picks `grid_name`, or the first grid of type GridT when the name is empty.
template <typename GridT>
typename GridT::Ptr read_grid(const char *path, const char *grid_name) {
    openvdb::io::File file(required_name(path, "path"));
    file.open();
    std::string name = grid_name != nullptr ? std::string(grid_name) : std::string();
    if (name.empty()) {
        openvdb::GridPtrVecPtr metas = file.readAllGridMetadata();
        for (const auto &meta : *metas) {
            if (meta->isType<GridT>()) {
                name = meta->getName();
                break;
            }
        }
        if (name.empty()) {
            file.close();
            throw openvdb::LookupError(std::string("no grid of type ") + GridT::gridType() +
                                       " in the file");
        }
    }
    if (!file.hasGrid(name)) {
        file.close();
        throw openvdb::LookupError("no grid named \"" + name + "\" in the file");
    }
    openvdb::GridBase::Ptr base = file.readGrid(name);
    file.close();
    typename GridT::Ptr grid = openvdb::gridPtrCast<GridT>(base);
    if (!grid) {
        throw openvdb::TypeError("grid \"" + name + "\" is a " + base->type() + ", not a " +
                                 GridT::gridType());
    }
    return grid;
}

double uniform_voxel_size(const openvdb::math::Transform &xform) {
    return xform.voxelSize()[0];
}

}  // namespace

struct WispVdbPoints {
    double voxel_size = 0.0;
    std::vector<float> position, velocity, color, alpha, pscale, age, orient;
    std::vector<int32_t> id;
    bool has_velocity = false, has_color = false, has_alpha = false, has_pscale = false,
         has_id = false, has_age = false, has_orient = false;
};

struct WispVdbDensity {
    double voxel_size = 0.0;
    int32_t grid_class = 0;
    std::vector<int32_t> ijk;
    std::vector<float> values;
};

namespace {

// The value type of attribute `name` ("vec3s", "quats"...), or "" when the
// grid has no points or no such attribute. Attributes of any stride but 1
// are refused: one value per point is all wisp reads.
std::string attribute_type(const openvdb::points::PointDataGrid &grid, const char *name) {
    auto leaf = grid.tree().cbeginLeaf();
    if (!leaf) {
        return "";
    }
    const size_t pos = leaf->attributeSet().find(name);
    if (pos == openvdb::points::AttributeSet::INVALID_POS) {
        return "";
    }
    const openvdb::points::AttributeArray &array = leaf->constAttributeArray(pos);
    if (array.stride() != 1) {
        throw openvdb::TypeError(std::string("attribute ") + name + " has " +
                                 std::to_string(array.stride()) + " values per point, not 1");
    }
    return array.type().first;
}

// Reads one attribute of every point of `grid` in leaf/voxel order, or
// returns false when the grid does not carry it. An attribute of another
// value type than T is an error naming both (rather than OpenVDB's "cannot
// bind handle").
template <typename T, typename Store>
bool read_attribute(const openvdb::points::PointDataGrid &grid, const char *name,
                    std::vector<Store> &out) {
    const std::string type = attribute_type(grid, name);
    if (type.empty()) {
        return false;
    }
    if (type != openvdb::typeNameAsString<T>()) {
        throw openvdb::TypeError(std::string("attribute ") + name + " is " + type + ", not " +
                                 openvdb::typeNameAsString<T>());
    }
    for (auto leaf = grid.tree().cbeginLeaf(); leaf; ++leaf) {
        openvdb::points::AttributeHandle<T> handle(leaf->constAttributeArray(name));
        for (auto idx = leaf->beginIndexAll(); idx; ++idx) {
            const T value = handle.get(*idx);
            if constexpr (openvdb::VecTraits<T>::IsVec || openvdb::QuatTraits<T>::IsQuat) {
                for (int k = 0; k < T::size; ++k) {
                    out.push_back(static_cast<Store>(value[k]));
                }
            } else {
                out.push_back(static_cast<Store>(value));
            }
        }
    }
    return true;
}

// `orient` as x y z w floats, from Houdini's 32-bit ("quats") or 64-bit
// ("quatd") quaternions; false when absent.
bool read_orient(const openvdb::points::PointDataGrid &grid, std::vector<float> &out) {
    if (attribute_type(grid, "orient") == openvdb::typeNameAsString<openvdb::math::Quatd>()) {
        return read_attribute<openvdb::math::Quatd>(grid, "orient", out);
    }
    return read_attribute<openvdb::math::Quats>(grid, "orient", out);
}

}  // namespace

extern "C" int wisp_vdb_write_points(const char *path, const char *grid_name,
                                     const WispVdbPointsIn *points, double voxel_size,
                                     char *err, size_t err_len) {
    return guarded(err, err_len, [&] {
        const std::string name = required_name(grid_name, "grid name");
        if (points == nullptr) {
            throw InvalidArgument("points must not be null");
        }
        const size_t n = points->count;
        if (n > 0 && points->position == nullptr) {
            throw InvalidArgument("position must not be null");
        }
        openvdb::points::PointDataGrid::Ptr grid;
        if (n == 0) {
            const double vs = voxel_size > 0.0 ? voxel_size : 0.1;
            grid = openvdb::points::PointDataGrid::create();
            grid->setTransform(openvdb::math::Transform::createLinearTransform(vs));
        } else {
            std::vector<openvdb::Vec3R> pos(n);
            for (size_t i = 0; i < n; ++i) {
                pos[i] = openvdb::Vec3R(points->position[3 * i], points->position[3 * i + 1],
                                        points->position[3 * i + 2]);
            }
            openvdb::points::PointAttributeVector<openvdb::Vec3R> pos_wrapper(pos);
            double vs = voxel_size;
            if (!(vs > 0.0)) {
                vs = openvdb::points::computeVoxelSize(pos_wrapper, 8);
            }
            auto xform = openvdb::math::Transform::createLinearTransform(vs);
            auto index =
                openvdb::tools::createPointIndexGrid<openvdb::tools::PointIndexGrid>(pos_wrapper,
                                                                                     *xform);
            grid = openvdb::points::createPointDataGrid<openvdb::points::NullCodec,
                                                        openvdb::points::PointDataGrid>(
                *index, pos_wrapper, *xform);
            if (points->velocity) add_attribute(*grid, *index, "v", to_vec3(points->velocity, n));
            if (points->color) add_attribute(*grid, *index, "Cd", to_vec3(points->color, n));
            if (points->alpha)
                add_attribute(*grid, *index, "Alpha",
                              std::vector<float>(points->alpha, points->alpha + n));
            if (points->pscale)
                add_attribute(*grid, *index, "pscale",
                              std::vector<float>(points->pscale, points->pscale + n));
            if (points->id)
                add_attribute(*grid, *index, "id",
                              std::vector<int32_t>(points->id, points->id + n));
            if (points->age)
                add_attribute(*grid, *index, "age",
                              std::vector<float>(points->age, points->age + n));
            if (points->orient)
                add_attribute(*grid, *index, "orient", to_quats(points->orient, n));
        }
        grid->setName(name);
        write_grid(path, grid);
    });
}

extern "C" int wisp_vdb_read_points(const char *path, const char *grid_name,
                                    WispVdbPoints **out, char *err, size_t err_len) {
    return guarded(err, err_len, [&] {
        if (out == nullptr) {
            throw InvalidArgument("out must not be null");
        }
        *out = nullptr;
        auto grid = read_grid<openvdb::points::PointDataGrid>(path, grid_name);
        auto result = std::make_unique<WispVdbPoints>();
        result->voxel_size = uniform_voxel_size(grid->transform());
        const openvdb::math::Transform &xform = grid->transform();
        for (auto leaf = grid->tree().cbeginLeaf(); leaf; ++leaf) {
            openvdb::points::AttributeHandle<openvdb::Vec3f> handle(
                leaf->constAttributeArray("P"));
            for (auto idx = leaf->beginIndexAll(); idx; ++idx) {
                // Positions are stored relative to their voxel centre: add
                // the centre in double precision before going to world space.
                const openvdb::Vec3d local = openvdb::Vec3d(handle.get(*idx)) +
                                             idx.getCoord().asVec3d();
                const openvdb::Vec3d world = xform.indexToWorld(local);
                result->position.push_back(static_cast<float>(world[0]));
                result->position.push_back(static_cast<float>(world[1]));
                result->position.push_back(static_cast<float>(world[2]));
            }
        }
        result->has_velocity = read_attribute<openvdb::Vec3f>(*grid, "v", result->velocity);
        result->has_color = read_attribute<openvdb::Vec3f>(*grid, "Cd", result->color);
        result->has_alpha = read_attribute<float>(*grid, "Alpha", result->alpha);
        result->has_pscale = read_attribute<float>(*grid, "pscale", result->pscale);
        result->has_id = read_attribute<int32_t>(*grid, "id", result->id);
        result->has_age = read_attribute<float>(*grid, "age", result->age);
        result->has_orient = read_orient(*grid, result->orient);
        *out = result.release();
    });
}

extern "C" void wisp_vdb_points_view(const WispVdbPoints *p, WispVdbPointsView *view) {
    if (p == nullptr || view == nullptr) {
        return;
    }
    view->count = p->position.size() / 3;
    view->voxel_size = p->voxel_size;
    view->position = p->position.data();
    view->velocity = p->has_velocity ? p->velocity.data() : nullptr;
    view->color = p->has_color ? p->color.data() : nullptr;
    view->alpha = p->has_alpha ? p->alpha.data() : nullptr;
    view->pscale = p->has_pscale ? p->pscale.data() : nullptr;
    view->id = p->has_id ? p->id.data() : nullptr;
    view->age = p->has_age ? p->age.data() : nullptr;
    view->orient = p->has_orient ? p->orient.data() : nullptr;
}

extern "C" void wisp_vdb_points_free(WispVdbPoints *points) { delete points; }

extern "C" int wisp_vdb_write_density(const char *path, const char *grid_name,
                                      double voxel_size, const int32_t *ijk,
                                      const float *values, size_t count, char *err,
                                      size_t err_len) {
    return guarded(err, err_len, [&] {
        const std::string name = required_name(grid_name, "grid name");
        if (!(voxel_size > 0.0)) {
            throw InvalidArgument("voxel size must be positive");
        }
        if (count > 0 && (ijk == nullptr || values == nullptr)) {
            throw InvalidArgument("voxel arrays must not be null");
        }
        openvdb::FloatGrid::Ptr grid = openvdb::FloatGrid::create(0.0f);
        grid->setTransform(openvdb::math::Transform::createLinearTransform(voxel_size));
        grid->setGridClass(openvdb::GRID_FOG_VOLUME);
        grid->setName(name);
        auto acc = grid->getAccessor();
        for (size_t i = 0; i < count; ++i) {
            const openvdb::Coord c(ijk[3 * i], ijk[3 * i + 1], ijk[3 * i + 2]);
            if (acc.isValueOn(c)) {
                throw InvalidArgument("voxel (" + std::to_string(c.x()) + ", " +
                                      std::to_string(c.y()) + ", " + std::to_string(c.z()) +
                                      ") given twice");
            }
            acc.setValue(c, values[i]);
        }
        write_grid(path, grid);
    });
}

extern "C" int wisp_vdb_read_density(const char *path, const char *grid_name,
                                     WispVdbDensity **out, char *err, size_t err_len) {
    return guarded(err, err_len, [&] {
        if (out == nullptr) {
            throw InvalidArgument("out must not be null");
        }
        *out = nullptr;
        auto grid = read_grid<openvdb::FloatGrid>(path, grid_name);
        // Active tiles stand for many voxels: expand them so callers see voxels only.
        grid->tree().voxelizeActiveTiles();
        auto result = std::make_unique<WispVdbDensity>();
        result->voxel_size = uniform_voxel_size(grid->transform());
        result->grid_class = static_cast<int32_t>(grid->getGridClass());
        for (auto it = grid->cbeginValueOn(); it; ++it) {
            const openvdb::Coord c = it.getCoord();
            result->ijk.push_back(c.x());
            result->ijk.push_back(c.y());
            result->ijk.push_back(c.z());
            result->values.push_back(*it);
        }
        *out = result.release();
    });
}

extern "C" void wisp_vdb_density_view(const WispVdbDensity *d, WispVdbDensityView *view) {
    if (d == nullptr || view == nullptr) {
        return;
    }
    view->count = d->values.size();
    view->voxel_size = d->voxel_size;
    view->grid_class = d->grid_class;
    view->ijk = d->ijk.data();
    view->values = d->values.data();
}

extern "C" void wisp_vdb_density_free(WispVdbDensity *density) { delete density; }

extern "C" int32_t wisp_vdb_library_version(void) {
    return openvdb::OPENVDB_LIBRARY_MAJOR_VERSION * 10000 + openvdb::OPENVDB_LIBRARY_MINOR_VERSION * 100 +
           openvdb::OPENVDB_LIBRARY_PATCH_VERSION;
}
