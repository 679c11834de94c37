/* vdb_shim.h: the C interface volbatch uses to read and write OpenVDB files.
 *
 * bindgen runs on this header only (never on OpenVDB's C++ headers). Every function catches
 * all C++ exceptions and returns VDB_OK or an error code, with a message copied into the
 * caller's `err` buffer (always NUL-terminated). Handles are opaque and freed by their
 * *_free function; a NULL handle is ignored by the free functions.
 */
#ifndef VOLBATCH_VDB_SHIM_H
#define VOLBATCH_VDB_SHIM_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

enum {
    VDB_OK = 0,
    /* OpenVDB threw (I/O error, bad file, ...): the message says what. */
    VDB_ERR_OPENVDB = 1,
    /* A grid asked for by name is not in the file. */
    VDB_ERR_NO_SUCH_GRID = 2,
    /* The grid's value type is not float or double. */
    VDB_ERR_VALUE_TYPE = 3,
    /* The grid's transform is not linear (e.g. a frustum map). */
    VDB_ERR_TRANSFORM = 4,
    /* A non-OpenVDB exception or an invalid argument. */
    VDB_ERR_OTHER = 5
};

#define VDB_NAME_LEN 256

/* grid_class values */
enum { VDB_CLASS_UNKNOWN = 0, VDB_CLASS_LEVEL_SET = 1, VDB_CLASS_FOG_VOLUME = 2, VDB_CLASS_STAGGERED = 3 };

/* What a grid is, read from the file's metadata without its voxels. */
typedef struct vdb_grid_info {
    char name[VDB_NAME_LEN];
    char value_type[64];
    int32_t grid_class;
    /* 1 when the transform is linear (then index_to_world is valid). */
    int32_t linear;
    /* Row-vector convention, as OpenVDB: world = [i j k 1] * m; m[3][0..3] is the
     * translation. Stored row-major: index_to_world[row * 4 + col]. */
    double index_to_world[16];
    double voxel_size[3];
    /* From the file's statistics metadata; -1 / has_bbox = 0 when the file has none. */
    int64_t active_voxels;
    int32_t has_bbox;
    int32_t bbox_min[3];
    int32_t bbox_max[3];
    /* Bytes of the grid in memory when it was written (file_mem_bytes), or -1. */
    int64_t mem_bytes;
} vdb_grid_info;

typedef struct vdb_file vdb_file;
typedef struct vdb_grid vdb_grid;

/* Opens a file (eager loading, no memory mapping) and reads every grid's metadata. */
int vdb_file_open(const char *path, vdb_file **out, char *err, size_t err_len);
void vdb_file_free(vdb_file *file);
size_t vdb_file_grid_count(const vdb_file *file);
/* Fills `out` for grid `index` (< vdb_file_grid_count). */
int vdb_file_grid_info(const vdb_file *file, size_t index, vdb_grid_info *out, char *err, size_t err_len);

/* Reads the voxels of grid `name` (float or double; double is converted to float) and
 * lists its leaves (8^3 voxels) and tiles. */
int vdb_file_read_grid(vdb_file *file, const char *name, vdb_grid **out, char *err, size_t err_len);
void vdb_grid_free(vdb_grid *grid);
/* Background value, leaf count and tile count (tiles: every tile whose value differs from
 * the background or that is active, at any tree level). */
float vdb_grid_background(const vdb_grid *grid);
size_t vdb_grid_leaf_count(const vdb_grid *grid);
size_t vdb_grid_tile_count(const vdb_grid *grid);
/* Inclusive index bounds of every leaf and tile listed; VDB_ERR_OTHER when there are none. */
int vdb_grid_bounds(const vdb_grid *grid, int32_t min[3], int32_t max[3]);
/* Copies leaf `index`: its origin (index coordinates of voxel (0,0,0)) and its 512 values
 * with x fastest, then y, then z: values[x + 8 * (y + 8 * z)]. Inactive voxels included. */
int vdb_grid_leaf(const vdb_grid *grid, size_t index, int32_t origin[3], float values[512]);
/* Copies tile `index`: inclusive index bounds and value. */
int vdb_grid_tile(const vdb_grid *grid, size_t index, int32_t min[3], int32_t max[3], float *value);

/* Writes one float grid named `name` from dense values (x fastest, then y, then z) of
 * `dims` points: index (i, j, k) is voxel (i, j, k) + `index_offset`. Voxels whose value is
 * within `tolerance` of `background` are left inactive (background); the tree is then
 * pruned with the same tolerance. `index_to_world` as in vdb_grid_info (row-vector, with
 * the offset already applied by the caller or not: it maps VDB index space to world).
 * grid_class is one of VDB_CLASS_*. */
int vdb_write_float_grid(const char *path, const char *name, const size_t dims[3], const int32_t index_offset[3],
                         const float *values, float background, float tolerance, const double index_to_world[16],
                         int32_t grid_class, char *err, size_t err_len);

#ifdef __cplusplus
}
#endif

#endif
