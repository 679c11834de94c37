// vdb_shim.cpp: the C shim over OpenVDB declared in vdb_shim.h (C++17).
// Every extern "C" function is wrapped in guard(), which catches all exceptions: an
// exception crossing into Rust would abort the process.
#include "vdb_shim.h"

#include <openvdb/openvdb.h>
#include <openvdb/io/File.h>
#include <openvdb/tools/Prune.h>

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace {

void set_err(char *err, size_t len, const std::string &msg) {
    if (err == nullptr || len == 0) return;
    size_t n = msg.size() < len - 1 ? msg.size() : len - 1;
    std::memcpy(err, msg.data(), n);
    err[n] = '\0';
}

struct ShimError {
    int code;
    std::string message;
};

template <typename F>
int guard(char *err, size_t len, F &&f) {
    try {
        f();
        set_err(err, len, "");
        return VDB_OK;
    } catch (const ShimError &e) {
        set_err(err, len, e.message);
        return e.code;
    } catch (const openvdb::Exception &e) {
        set_err(err, len, e.what());
        return VDB_ERR_OPENVDB;
    } catch (const std::exception &e) {
        set_err(err, len, std::string("C++ exception: ") + e.what());
        return VDB_ERR_OTHER;
    } catch (...) {
        set_err(err, len, "unknown C++ exception");
        return VDB_ERR_OTHER;
    }
}

void init_once() {
    static std::once_flag flag;
    std::call_once(flag, [] { openvdb::initialize(); });
}

void copy_name(char *dst, size_t cap, const std::string &s) {
    size_t n = s.size() < cap - 1 ? s.size() : cap - 1;
    std::memcpy(dst, s.data(), n);
    dst[n] = '\0';
}

int class_code(openvdb::GridClass c) {
    switch (c) {
    case openvdb::GRID_LEVEL_SET: return VDB_CLASS_LEVEL_SET;
    case openvdb::GRID_FOG_VOLUME: return VDB_CLASS_FOG_VOLUME;
    case openvdb::GRID_STAGGERED: return VDB_CLASS_STAGGERED;
    default: return VDB_CLASS_UNKNOWN;
    }
}

struct Tile {
    int32_t min[3];
    int32_t max[3];
    float value;
};

}  // namespace

struct vdb_file {
    std::unique_ptr<openvdb::io::File> file;
    openvdb::GridPtrVecPtr meta;
};

struct vdb_grid {
    openvdb::FloatGrid::Ptr f;
    openvdb::DoubleGrid::Ptr d;
    std::vector<const void *> leaves;
    std::vector<Tile> tiles;
    float background = 0.0f;
};

namespace {

template <typename GridT>
void index_grid(vdb_grid &g, const GridT &grid) {
    using TreeT = typename GridT::TreeType;
    const TreeT &tree = grid.tree();
    g.background = static_cast<float>(tree.background());
    for (auto it = tree.cbeginLeaf(); it; ++it) g.leaves.push_back(&*it);
    auto it = tree.cbeginValueAll();
    it.setMaxDepth(TreeT::ValueAllCIter::LEAF_DEPTH - 1);  // tiles only, no leaf voxels
    for (; it; ++it) {
        const auto v = *it;
        if (!it.isValueOn() && v == tree.background()) continue;
        openvdb::CoordBBox box;
        it.getBoundingBox(box);
        Tile t;
        for (int a = 0; a < 3; ++a) {
            t.min[a] = box.min()[a];
            t.max[a] = box.max()[a];
        }
        t.value = static_cast<float>(v);
        g.tiles.push_back(t);
    }
}

template <typename LeafT>
void copy_leaf(const LeafT *leaf, int32_t origin[3], float values[512]) {
    const openvdb::Coord o = leaf->origin();
    origin[0] = o.x();
    origin[1] = o.y();
    origin[2] = o.z();
    for (int x = 0; x < 8; ++x)
        for (int y = 0; y < 8; ++y)
            for (int z = 0; z < 8; ++z)
                values[x + 8 * (y + 8 * z)] = static_cast<float>(leaf->getValue((x << 6) | (y << 3) | z));
}

}  // namespace

extern "C" {

int vdb_file_open(const char *path, vdb_file **out, char *err, size_t err_len) {
    return guard(err, err_len, [&] {
        if (path == nullptr || out == nullptr) throw ShimError{VDB_ERR_OTHER, "null argument"};
        *out = nullptr;
        init_once();
        auto f = std::make_unique<vdb_file>();
        f->file = std::make_unique<openvdb::io::File>(path);
        f->file->setCopyMaxBytes(0);
        f->file->open(/*delayLoad=*/false);
        f->meta = f->file->readAllGridMetadata();
        *out = f.release();
    });
}

void vdb_file_free(vdb_file *file) {
    if (file == nullptr) return;
    try {
        if (file->file && file->file->isOpen()) file->file->close();
    } catch (...) {
    }
    delete file;
}

size_t vdb_file_grid_count(const vdb_file *file) {
    return file && file->meta ? file->meta->size() : 0;
}

int vdb_file_grid_info(const vdb_file *file, size_t index, vdb_grid_info *out, char *err, size_t err_len) {
    return guard(err, err_len, [&] {
        if (file == nullptr || out == nullptr || index >= vdb_file_grid_count(file))
            throw ShimError{VDB_ERR_OTHER, "grid index out of range"};
        std::memset(out, 0, sizeof(*out));
        const openvdb::GridBase::Ptr &g = (*file->meta)[index];
        copy_name(out->name, sizeof out->name, g->getName());
        copy_name(out->value_type, sizeof out->value_type, g->valueType());
        out->grid_class = class_code(g->getGridClass());
        const openvdb::math::Transform &xf = g->transform();
        out->linear = xf.isLinear() ? 1 : 0;
        if (out->linear) {
            const openvdb::Mat4d m = xf.baseMap()->getAffineMap()->getMat4();
            for (int r = 0; r < 4; ++r)
                for (int c = 0; c < 4; ++c) out->index_to_world[r * 4 + c] = m(r, c);
        }
        const openvdb::Vec3d vs = xf.voxelSize();
        for (int a = 0; a < 3; ++a) out->voxel_size[a] = vs[a];
        out->active_voxels = -1;
        out->mem_bytes = -1;
        if (auto m = g->getMetadata<openvdb::Int64Metadata>(openvdb::GridBase::META_FILE_VOXEL_COUNT))
            out->active_voxels = m->value();
        if (auto m = g->getMetadata<openvdb::Int64Metadata>(openvdb::GridBase::META_FILE_MEM_BYTES))
            out->mem_bytes = m->value();
        auto lo = g->getMetadata<openvdb::Vec3IMetadata>(openvdb::GridBase::META_FILE_BBOX_MIN);
        auto hi = g->getMetadata<openvdb::Vec3IMetadata>(openvdb::GridBase::META_FILE_BBOX_MAX);
        if (lo && hi) {
            out->has_bbox = 1;
            for (int a = 0; a < 3; ++a) {
                out->bbox_min[a] = lo->value()[a];
                out->bbox_max[a] = hi->value()[a];
            }
        }
    });
}

int vdb_file_read_grid(vdb_file *file, const char *name, vdb_grid **out, char *err, size_t err_len) {
    return guard(err, err_len, [&] {
        if (file == nullptr || name == nullptr || out == nullptr) throw ShimError{VDB_ERR_OTHER, "null argument"};
        *out = nullptr;
        if (!file->file->hasGrid(name))
            throw ShimError{VDB_ERR_NO_SUCH_GRID, std::string("no grid named `") + name + "`"};
        openvdb::GridBase::Ptr base = file->file->readGrid(name);
        if (!base->transform().isLinear())
            throw ShimError{VDB_ERR_TRANSFORM, "the grid's transform (" + base->transform().mapType() +
                                                   ") is not linear; only linear (affine) maps are supported"};
        auto g = std::make_unique<vdb_grid>();
        if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(base)) {
            g->f = f;
            index_grid(*g, *f);
        } else if (auto d = openvdb::gridPtrCast<openvdb::DoubleGrid>(base)) {
            g->d = d;
            index_grid(*g, *d);
        } else {
            throw ShimError{VDB_ERR_VALUE_TYPE, "grid `" + std::string(name) + "` has values of type " +
                                                    base->valueType() + ", not a scalar float or double"};
        }
        *out = g.release();
    });
}

void vdb_grid_free(vdb_grid *grid) { delete grid; }

float vdb_grid_background(const vdb_grid *grid) { return grid ? grid->background : 0.0f; }

size_t vdb_grid_leaf_count(const vdb_grid *grid) { return grid ? grid->leaves.size() : 0; }

size_t vdb_grid_tile_count(const vdb_grid *grid) { return grid ? grid->tiles.size() : 0; }

int vdb_grid_bounds(const vdb_grid *grid, int32_t min[3], int32_t max[3]) {
    if (grid == nullptr || min == nullptr || max == nullptr) return VDB_ERR_OTHER;
    if (grid->leaves.empty() && grid->tiles.empty()) return VDB_ERR_OTHER;
    int32_t lo[3] = {INT32_MAX, INT32_MAX, INT32_MAX}, hi[3] = {INT32_MIN, INT32_MIN, INT32_MIN};
    auto see = [&](const openvdb::Coord &a, const openvdb::Coord &b) {
        for (int i = 0; i < 3; ++i) {
            lo[i] = std::min(lo[i], a[i]);
            hi[i] = std::max(hi[i], b[i]);
        }
    };
    for (const void *p : grid->leaves) {
        const openvdb::Coord o = grid->f ? static_cast<const openvdb::FloatGrid::TreeType::LeafNodeType *>(p)->origin()
                                         : static_cast<const openvdb::DoubleGrid::TreeType::LeafNodeType *>(p)->origin();
        see(o, o.offsetBy(7));
    }
    for (const Tile &t : grid->tiles) see(openvdb::Coord(t.min[0], t.min[1], t.min[2]), openvdb::Coord(t.max[0], t.max[1], t.max[2]));
    for (int i = 0; i < 3; ++i) {
        min[i] = lo[i];
        max[i] = hi[i];
    }
    return VDB_OK;
}

int vdb_grid_leaf(const vdb_grid *grid, size_t index, int32_t origin[3], float values[512]) {
    if (grid == nullptr || index >= grid->leaves.size() || origin == nullptr || values == nullptr)
        return VDB_ERR_OTHER;
    try {
        if (grid->f)
            copy_leaf(static_cast<const openvdb::FloatGrid::TreeType::LeafNodeType *>(grid->leaves[index]), origin, values);
        else
            copy_leaf(static_cast<const openvdb::DoubleGrid::TreeType::LeafNodeType *>(grid->leaves[index]), origin, values);
    } catch (...) {
        return VDB_ERR_OTHER;
    }
    return VDB_OK;
}

int vdb_grid_tile(const vdb_grid *grid, size_t index, int32_t min[3], int32_t max[3], float *value) {
    if (grid == nullptr || index >= grid->tiles.size() || min == nullptr || max == nullptr || value == nullptr)
        return VDB_ERR_OTHER;
    const Tile &t = grid->tiles[index];
    for (int a = 0; a < 3; ++a) {
        min[a] = t.min[a];
        max[a] = t.max[a];
    }
    *value = t.value;
    return VDB_OK;
}

int vdb_write_float_grid(const char *path, const char *name, const size_t dims[3], const int32_t index_offset[3],
                         const float *values, float background, float tolerance, const double index_to_world[16],
                         int32_t grid_class, char *err, size_t err_len) {
    return guard(err, err_len, [&] {
        if (path == nullptr || name == nullptr || dims == nullptr || index_offset == nullptr || values == nullptr ||
            index_to_world == nullptr)
            throw ShimError{VDB_ERR_OTHER, "null argument"};
        init_once();
        auto grid = openvdb::FloatGrid::create(background);
        auto acc = grid->getAccessor();
        const size_t nx = dims[0], ny = dims[1], nz = dims[2];
        for (size_t k = 0; k < nz; ++k)
            for (size_t j = 0; j < ny; ++j)
                for (size_t i = 0; i < nx; ++i) {
                    const float v = values[i + nx * (j + ny * k)];
                    if (!(std::fabs(v - background) <= tolerance))
                        acc.setValueOn(openvdb::Coord(int32_t(i) + index_offset[0], int32_t(j) + index_offset[1],
                                                      int32_t(k) + index_offset[2]),
                                       v);
                }
        openvdb::tools::prune(grid->tree(), tolerance);
        openvdb::Mat4d m;
        for (int r = 0; r < 4; ++r)
            for (int c = 0; c < 4; ++c) m(r, c) = index_to_world[r * 4 + c];
        grid->setTransform(openvdb::math::Transform::createLinearTransform(m));
        grid->setName(name);
        switch (grid_class) {
        case VDB_CLASS_LEVEL_SET: grid->setGridClass(openvdb::GRID_LEVEL_SET); break;
        case VDB_CLASS_FOG_VOLUME: grid->setGridClass(openvdb::GRID_FOG_VOLUME); break;
        default: grid->setGridClass(openvdb::GRID_UNKNOWN); break;
        }
        openvdb::GridPtrVec grids;
        grids.push_back(grid);
        openvdb::io::File file(path);
        file.write(grids);
        file.close();
    });
}

}  // extern "C"
