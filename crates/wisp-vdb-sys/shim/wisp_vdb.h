/*
 * wisp_vdb.h - plain-C interface of the wisp OpenVDB shim (shim/wisp_vdb.cpp).
 *
 * Every function catches every C++ exception and reports it as a return code
 * (WISP_VDB_OK on success) plus a NUL-terminated message written into the
 * caller's buffer `err` of `err_len` bytes (truncated to fit). No C++ type
 * crosses this boundary.
 */
#ifndef WISP_VDB_H
#define WISP_VDB_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Return codes. */
#define WISP_VDB_OK 0
/* A caller-supplied argument was invalid (null pointer, bad size, bad name). */
#define WISP_VDB_ERR_INVALID 1
/* The file could not be opened, read or written. */
#define WISP_VDB_ERR_IO 2
/* OpenVDB reported an error (wrong grid type, missing attribute, corrupt data). */
#define WISP_VDB_ERR_OPENVDB 3
/* Memory allocation failed. */
#define WISP_VDB_ERR_ALLOC 4
/* Any other C++ exception. */
#define WISP_VDB_ERR_OTHER 5

/*
 * Particle attributes of one frame, structure of arrays, `count` entries each.
 * `position` is required; every other pointer may be null to leave the
 * attribute out. Vectors are packed xyz floats (3 * count values);
 * `orient` is packed x y z w quaternions (4 * count values, the real part
 * last, as Houdini's `orient`).
 */
typedef struct WispVdbPointsIn {
    size_t count;
    const float *position; /* P, world space */
    const float *velocity; /* v */
    const float *color;    /* Cd (rgb) */
    const float *alpha;    /* Alpha */
    const float *pscale;   /* pscale (radius) */
    const int32_t *id;     /* id */
    const float *age;      /* age */
    const float *orient;   /* orient (quats: TypedAttributeArray<Quat<float>>) */
} WispVdbPointsIn;

/*
 * Write one PointDataGrid named `grid_name` to `path`, attributes stored
 * uncompressed (no lossy codec). `voxel_size` <= 0 picks the size OpenVDB
 * suggests for about 8 points per voxel.
 */
int wisp_vdb_write_points(const char *path, const char *grid_name,
                          const WispVdbPointsIn *points, double voxel_size,
                          char *err, size_t err_len);

/* Points read back from a file; owned by the shim, freed with wisp_vdb_points_free. */
typedef struct WispVdbPoints WispVdbPoints;

/*
 * Borrowed view of read points, valid until wisp_vdb_points_free. Absent
 * attributes are null pointers.
 */
typedef struct WispVdbPointsView {
    size_t count;
    double voxel_size;
    const float *position;
    const float *velocity;
    const float *color;
    const float *alpha;
    const float *pscale;
    const int32_t *id;
    const float *age;
    const float *orient; /* x y z w per point */
} WispVdbPointsView;

/*
 * Read the PointDataGrid named `grid_name` (or the first PointDataGrid when
 * `grid_name` is null or empty) from `path`. Points come in the file's order.
 * `orient` is read from a quats or quatd attribute (a vec4 one is refused).
 * On success *out owns the result.
 */
int wisp_vdb_read_points(const char *path, const char *grid_name,
                         WispVdbPoints **out, char *err, size_t err_len);

/* Fill `view` from `points` (both non-null). */
void wisp_vdb_points_view(const WispVdbPoints *points, WispVdbPointsView *view);

/* Free points returned by wisp_vdb_read_points; null is allowed. */
void wisp_vdb_points_free(WispVdbPoints *points);

/*
 * Write a fog-volume FloatGrid named `grid_name` to `path`: `count` active
 * voxels with index coordinates `ijk` (3 * count ints) and `values`, on a
 * linear transform of `voxel_size` (voxel (i,j,k) is centred at
 * (i,j,k) * voxel_size in world space). Background is 0. Duplicate
 * coordinates are an error.
 */
int wisp_vdb_write_density(const char *path, const char *grid_name,
                           double voxel_size, const int32_t *ijk,
                           const float *values, size_t count,
                           char *err, size_t err_len);

/* A float grid read back from a file, freed with wisp_vdb_density_free. */
typedef struct WispVdbDensity WispVdbDensity;

/* Borrowed view of a read float grid: active voxels in tree order. */
typedef struct WispVdbDensityView {
    size_t count;
    double voxel_size;
    int32_t grid_class; /* 0 unknown, 1 level set, 2 fog volume, 3 staggered */
    const int32_t *ijk;
    const float *values;
} WispVdbDensityView;

/*
 * Read the FloatGrid named `grid_name` (or the first FloatGrid when null or
 * empty) from `path`: every active voxel and its value.
 */
int wisp_vdb_read_density(const char *path, const char *grid_name,
                          WispVdbDensity **out, char *err, size_t err_len);

/* Fill `view` from `density` (both non-null). */
void wisp_vdb_density_view(const WispVdbDensity *density, WispVdbDensityView *view);

/* Free a grid returned by wisp_vdb_read_density; null is allowed. */
void wisp_vdb_density_free(WispVdbDensity *density);

/* OpenVDB library version as major * 10000 + minor * 100 + patch. */
int32_t wisp_vdb_library_version(void);

#ifdef __cplusplus
}
#endif

#endif /* WISP_VDB_H */
