/* gl_funcs.h -- the GL 4.5 core entry points the renderer uses, loaded at
 * run time through the platform's proc-address function (gl.c).  Include
 * this (via gl.h) instead of any GL header; code calls glFoo as usual.
 * To use a new entry point, add it to LM_GL_FUNCS. */
#ifndef LM_GL_FUNCS_H
#define LM_GL_FUNCS_H

#include <GL/glcorearb.h>

#define LM_GL_FUNCS(X)                                                        \
	X(PFNGLGETSTRINGPROC, glGetString)                                    \
	X(PFNGLGETERRORPROC, glGetError)                                      \
	X(PFNGLGETINTEGERVPROC, glGetIntegerv)                                \
	X(PFNGLCREATESHADERPROC, glCreateShader)                              \
	X(PFNGLSHADERSOURCEPROC, glShaderSource)                              \
	X(PFNGLCOMPILESHADERPROC, glCompileShader)                            \
	X(PFNGLGETSHADERIVPROC, glGetShaderiv)                                \
	X(PFNGLGETSHADERINFOLOGPROC, glGetShaderInfoLog)                      \
	X(PFNGLDELETESHADERPROC, glDeleteShader)                              \
	X(PFNGLCREATEPROGRAMPROC, glCreateProgram)                            \
	X(PFNGLATTACHSHADERPROC, glAttachShader)                              \
	X(PFNGLLINKPROGRAMPROC, glLinkProgram)                                \
	X(PFNGLGETPROGRAMIVPROC, glGetProgramiv)                              \
	X(PFNGLGETPROGRAMINFOLOGPROC, glGetProgramInfoLog)                    \
	X(PFNGLDELETEPROGRAMPROC, glDeleteProgram)                            \
	X(PFNGLUSEPROGRAMPROC, glUseProgram)                                  \
	X(PFNGLGETUNIFORMLOCATIONPROC, glGetUniformLocation)                  \
	X(PFNGLUNIFORM1IPROC, glUniform1i)                                    \
	X(PFNGLUNIFORM1UIPROC, glUniform1ui)                                  \
	X(PFNGLUNIFORM1FPROC, glUniform1f)                                    \
	X(PFNGLUNIFORM2FPROC, glUniform2f)                                    \
	X(PFNGLUNIFORM3FPROC, glUniform3f)                                    \
	X(PFNGLUNIFORM4FPROC, glUniform4f)                                    \
	X(PFNGLUNIFORM4FVPROC, glUniform4fv)                                  \
	X(PFNGLUNIFORMMATRIX4FVPROC, glUniformMatrix4fv)                      \
	X(PFNGLGENBUFFERSPROC, glGenBuffers)                                  \
	X(PFNGLDELETEBUFFERSPROC, glDeleteBuffers)                            \
	X(PFNGLBINDBUFFERPROC, glBindBuffer)                                  \
	X(PFNGLBUFFERDATAPROC, glBufferData)                                  \
	X(PFNGLBUFFERSUBDATAPROC, glBufferSubData)                            \
	X(PFNGLGETBUFFERSUBDATAPROC, glGetBufferSubData)                      \
	X(PFNGLBINDBUFFERBASEPROC, glBindBufferBase)                          \
	X(PFNGLGENVERTEXARRAYSPROC, glGenVertexArrays)                        \
	X(PFNGLBINDVERTEXARRAYPROC, glBindVertexArray)                        \
	X(PFNGLDELETEVERTEXARRAYSPROC, glDeleteVertexArrays)                  \
	X(PFNGLENABLEVERTEXATTRIBARRAYPROC, glEnableVertexAttribArray)        \
	X(PFNGLVERTEXATTRIBPOINTERPROC, glVertexAttribPointer)                \
	X(PFNGLGENTEXTURESPROC, glGenTextures)                                \
	X(PFNGLDELETETEXTURESPROC, glDeleteTextures)                          \
	X(PFNGLBINDTEXTUREPROC, glBindTexture)                                \
	X(PFNGLTEXPARAMETERIPROC, glTexParameteri)                            \
	X(PFNGLTEXIMAGE2DPROC, glTexImage2D)                                  \
	X(PFNGLTEXSTORAGE2DPROC, glTexStorage2D)                              \
	X(PFNGLACTIVETEXTUREPROC, glActiveTexture)                            \
	X(PFNGLGENFRAMEBUFFERSPROC, glGenFramebuffers)                        \
	X(PFNGLDELETEFRAMEBUFFERSPROC, glDeleteFramebuffers)                  \
	X(PFNGLBINDFRAMEBUFFERPROC, glBindFramebuffer)                        \
	X(PFNGLFRAMEBUFFERTEXTURE2DPROC, glFramebufferTexture2D)              \
	X(PFNGLCHECKFRAMEBUFFERSTATUSPROC, glCheckFramebufferStatus)          \
	X(PFNGLDRAWBUFFERPROC, glDrawBuffer)                                  \
	X(PFNGLREADBUFFERPROC, glReadBuffer)                                  \
	X(PFNGLVIEWPORTPROC, glViewport)                                      \
	X(PFNGLCLEARPROC, glClear)                                            \
	X(PFNGLCLEARCOLORPROC, glClearColor)                                  \
	X(PFNGLCLEARDEPTHPROC, glClearDepth)                                  \
	X(PFNGLENABLEPROC, glEnable)                                          \
	X(PFNGLDISABLEPROC, glDisable)                                        \
	X(PFNGLDEPTHFUNCPROC, glDepthFunc)                                    \
	X(PFNGLDEPTHMASKPROC, glDepthMask)                                    \
	X(PFNGLBLENDFUNCPROC, glBlendFunc)                                    \
	X(PFNGLPOLYGONOFFSETPROC, glPolygonOffset)                            \
	X(PFNGLDRAWARRAYSPROC, glDrawArrays)                                  \
	X(PFNGLDRAWELEMENTSPROC, glDrawElements)                              \
	X(PFNGLMULTIDRAWELEMENTSPROC, glMultiDrawElements)                    \
	X(PFNGLREADPIXELSPROC, glReadPixels)                                  \
	X(PFNGLPIXELSTOREIPROC, glPixelStorei)                                \
	X(PFNGLFINISHPROC, glFinish)                                          \
	X(PFNGLDISPATCHCOMPUTEPROC, glDispatchCompute)                        \
	X(PFNGLMEMORYBARRIERPROC, glMemoryBarrier)                            \
	X(PFNGLCLIPCONTROLPROC, glClipControl)                                \
	X(PFNGLCOLORMASKPROC, glColorMask)

#define LM_GL_DECLARE(type, name) extern type lm_##name;
LM_GL_FUNCS(LM_GL_DECLARE)
#undef LM_GL_DECLARE

#define glGetString lm_glGetString
#define glGetError lm_glGetError
#define glGetIntegerv lm_glGetIntegerv
#define glCreateShader lm_glCreateShader
#define glShaderSource lm_glShaderSource
#define glCompileShader lm_glCompileShader
#define glGetShaderiv lm_glGetShaderiv
#define glGetShaderInfoLog lm_glGetShaderInfoLog
#define glDeleteShader lm_glDeleteShader
#define glCreateProgram lm_glCreateProgram
#define glAttachShader lm_glAttachShader
#define glLinkProgram lm_glLinkProgram
#define glGetProgramiv lm_glGetProgramiv
#define glGetProgramInfoLog lm_glGetProgramInfoLog
#define glDeleteProgram lm_glDeleteProgram
#define glUseProgram lm_glUseProgram
#define glGetUniformLocation lm_glGetUniformLocation
#define glUniform1i lm_glUniform1i
#define glUniform1ui lm_glUniform1ui
#define glUniform1f lm_glUniform1f
#define glUniform2f lm_glUniform2f
#define glUniform3f lm_glUniform3f
#define glUniform4f lm_glUniform4f
#define glUniform4fv lm_glUniform4fv
#define glUniformMatrix4fv lm_glUniformMatrix4fv
#define glGenBuffers lm_glGenBuffers
#define glDeleteBuffers lm_glDeleteBuffers
#define glBindBuffer lm_glBindBuffer
#define glBufferData lm_glBufferData
#define glBufferSubData lm_glBufferSubData
#define glGetBufferSubData lm_glGetBufferSubData
#define glBindBufferBase lm_glBindBufferBase
#define glGenVertexArrays lm_glGenVertexArrays
#define glBindVertexArray lm_glBindVertexArray
#define glDeleteVertexArrays lm_glDeleteVertexArrays
#define glEnableVertexAttribArray lm_glEnableVertexAttribArray
#define glVertexAttribPointer lm_glVertexAttribPointer
#define glGenTextures lm_glGenTextures
#define glDeleteTextures lm_glDeleteTextures
#define glBindTexture lm_glBindTexture
#define glTexParameteri lm_glTexParameteri
#define glTexImage2D lm_glTexImage2D
#define glTexStorage2D lm_glTexStorage2D
#define glActiveTexture lm_glActiveTexture
#define glGenFramebuffers lm_glGenFramebuffers
#define glDeleteFramebuffers lm_glDeleteFramebuffers
#define glBindFramebuffer lm_glBindFramebuffer
#define glFramebufferTexture2D lm_glFramebufferTexture2D
#define glCheckFramebufferStatus lm_glCheckFramebufferStatus
#define glDrawBuffer lm_glDrawBuffer
#define glReadBuffer lm_glReadBuffer
#define glViewport lm_glViewport
#define glClear lm_glClear
#define glClearColor lm_glClearColor
#define glClearDepth lm_glClearDepth
#define glEnable lm_glEnable
#define glDisable lm_glDisable
#define glDepthFunc lm_glDepthFunc
#define glDepthMask lm_glDepthMask
#define glBlendFunc lm_glBlendFunc
#define glPolygonOffset lm_glPolygonOffset
#define glDrawArrays lm_glDrawArrays
#define glDrawElements lm_glDrawElements
#define glMultiDrawElements lm_glMultiDrawElements
#define glReadPixels lm_glReadPixels
#define glPixelStorei lm_glPixelStorei
#define glFinish lm_glFinish
#define glDispatchCompute lm_glDispatchCompute
#define glMemoryBarrier lm_glMemoryBarrier
#define glClipControl lm_glClipControl
#define glColorMask lm_glColorMask

#endif
