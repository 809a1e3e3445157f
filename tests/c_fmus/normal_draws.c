/* normal_draws LIBRARY SEED N OUT: loads a TripleStepControllerC binary (a .so with dlopen, a .dll
 * with LoadLibrary where _WIN32), calls its test hook triple_step_c_standard_normal(SEED, N) and
 * writes the N doubles (binary64, little-endian) and then the 4 path counts (int64) to the file OUT.
 * For tests/c_fmus/test_numpy_normal_c.py: the win64 draws under wine against numpy's. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#define OPEN(path) ((void *)LoadLibraryA(path))
#define SYMBOL(handle, name) ((void *)GetProcAddress((HMODULE)(handle), name))
#else
#include <dlfcn.h>
#define OPEN(path) dlopen(path, RTLD_NOW | RTLD_LOCAL)
#define SYMBOL(handle, name) dlsym(handle, name)
#endif

typedef void Draws(uint64_t seed, int64_t n, double *out, int64_t *paths);

int main(int argc, char **argv)
{
    void *library, *symbol;
    Draws *draws;
    double *out;
    int64_t n, paths[4];
    FILE *file;
    if (argc != 5) {
        fprintf(stderr, "usage: normal_draws LIBRARY SEED N OUT\n");
        return 2;
    }
    n = strtoll(argv[3], NULL, 10);
    if (!(library = OPEN(argv[1])) || !(symbol = SYMBOL(library, "triple_step_c_standard_normal"))) {
        fprintf(stderr, "normal_draws: cannot load triple_step_c_standard_normal from %s\n", argv[1]);
        return 2;
    }
    memcpy(&draws, &symbol, sizeof symbol);
    if (n < 0 || !(out = malloc(sizeof(double) * (size_t)(n ? n : 1)))) return 2;
    draws(strtoull(argv[2], NULL, 10), n, out, paths);
    if (!(file = fopen(argv[4], "wb"))) return 2;
    fwrite(out, sizeof(double), (size_t)n, file);
    fwrite(paths, sizeof(int64_t), 4, file);
    fclose(file);
    free(out);
    return 0;
}
